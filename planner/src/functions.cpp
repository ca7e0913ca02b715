#include "hatp/functions.hpp"

#include <dlfcn.h>

#include <cmath>
#include <stdexcept>

namespace hatp {
namespace {

class SimpleFunction : public ExternalFunction {
 public:
  SimpleFunction(BaseKind result, int arity, std::function<double(std::span<const Value>)> fn)
      : result_(result), arity_(arity), fn_(std::move(fn)) {}
  BaseKind resultKind() const override { return result_; }
  int arity() const override { return arity_; }
  FunctionResult call(const FunctionCall& c) const override {
    FunctionResult r;
    r.number = fn_(c.args);
    return r;
  }

 private:
  BaseKind result_;
  int arity_;
  std::function<double(std::span<const Value>)> fn_;
};

}  // namespace

FunctionRegistry::FunctionRegistry() {
  // Built-ins work on integers (the language's numbers); NULL arguments give 0.
  auto arg = [](std::span<const Value> a, size_t i) {
    return a[i] == kNull ? 0.0 : static_cast<double>(a[i]);
  };
  addSimple("abs", BaseKind::Int, 1, [arg](auto a) { return std::fabs(arg(a, 0)); });
  addSimple("min", BaseKind::Int, 2, [arg](auto a) { return std::min(arg(a, 0), arg(a, 1)); });
  addSimple("max", BaseKind::Int, 2, [arg](auto a) { return std::max(arg(a, 0), arg(a, 1)); });
}

void FunctionRegistry::add(std::string name, std::shared_ptr<const ExternalFunction> fn) {
  functions_[std::move(name)] = std::move(fn);
}

void FunctionRegistry::addSimple(std::string name, BaseKind result, int arity,
                                 std::function<double(std::span<const Value>)> fn) {
  add(std::move(name), std::make_shared<SimpleFunction>(result, arity, std::move(fn)));
}

const ExternalFunction* FunctionRegistry::find(const std::string& name) const {
  auto it = functions_.find(name);
  return it == functions_.end() ? nullptr : it->second.get();
}

std::shared_ptr<const ExternalFunction> FunctionRegistry::share(const std::string& name) const {
  auto it = functions_.find(name);
  return it == functions_.end() ? nullptr : it->second;
}

void FunctionRegistry::loadPlugin(const std::string& path) {
  // The handle is kept open for the life of the process: functions live in it.
  void* handle = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
  if (!handle) throw std::runtime_error("cannot load plugin '" + path + "': " + dlerror());
  auto reg = reinterpret_cast<hatp_register_functions_fn>(dlsym(handle, "hatp_register_functions"));
  if (!reg) {
    dlclose(handle);
    throw std::runtime_error("plugin '" + path + "' does not export hatp_register_functions");
  }
  reg(*this);
}

}  // namespace hatp
