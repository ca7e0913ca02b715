// A plugin as a user would write one: registers C++ functions by name.
#include "hatp/functions.hpp"

extern "C" void hatp_register_functions(hatp::FunctionRegistry& registry) {
  // twice(x) = 2x
  registry.addSimple("twice", hatp::BaseKind::Int, 1,
                     [](std::span<const hatp::Value> a) { return 2.0 * static_cast<double>(a[0]); });
  // halfCost() = 0.5, a non-integer cost
  registry.addSimple("halfCost", hatp::BaseKind::Number, 0,
                     [](std::span<const hatp::Value>) { return 0.5; });
}
