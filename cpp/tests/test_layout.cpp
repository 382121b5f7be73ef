#include "check.hpp"
#include "hsr/layout.hpp"

TEST_MAIN
