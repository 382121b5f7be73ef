#include "hsr/sync.hpp"
