#include "hsr/layout.hpp"
