// Pack<T, n> and Lanes<T> live with the other instruction-set-specific code in
// kernels/pack.hpp; this header keeps the old include path working for the NMPC's files.
#pragma once

#include "nmpcm/core/kernels/pack.hpp"
