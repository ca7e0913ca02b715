#include <gtest/gtest.h>
#include "hatp/model.hpp"
TEST(Smoke, Compiles) { SUCCEED(); }
