#include "check.hpp"
#include "hsr/estimator.hpp"

TEST_MAIN
