#include "check.hpp"
#include "hsr/sync.hpp"

TEST_MAIN
