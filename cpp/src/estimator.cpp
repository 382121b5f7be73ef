#include "hsr/estimator.hpp"
