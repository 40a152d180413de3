#include "vgl/version.hpp"
