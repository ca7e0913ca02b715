#pragma once
// Builders of HATP syntax tree nodes, for the translation and the passes that rewrite it.
#include <memory>
#include <string>

#include "hatp/ast.hpp"

namespace hatp::hddl {

inline ast::ExprPtr mkExpr(ast::Expr::Kind kind, SourceLoc loc) {
  auto e = std::make_unique<ast::Expr>();
  e->kind = kind;
  e->loc = loc;
  return e;
}
inline ast::ExprPtr nameExpr(std::string text, SourceLoc loc) {
  auto e = mkExpr(ast::Expr::Kind::Name, loc);
  e->text = std::move(text);
  return e;
}
inline ast::ExprPtr boolExpr(bool v, SourceLoc loc) {
  auto e = mkExpr(ast::Expr::Kind::Bool, loc);
  e->ival = v ? 1 : 0;
  return e;
}
inline ast::ExprPtr intExpr(int64_t v, SourceLoc loc) {
  auto e = mkExpr(ast::Expr::Kind::Int, loc);
  e->ival = v;
  return e;
}
inline ast::ExprPtr attrExpr(ast::ExprPtr base, std::string attr, SourceLoc loc) {
  auto e = mkExpr(ast::Expr::Kind::Attr, loc);
  e->text = std::move(attr);
  e->args.push_back(std::move(base));
  return e;
}
inline ast::ExprPtr binaryExpr(std::string op, ast::ExprPtr l, ast::ExprPtr r, SourceLoc loc) {
  auto e = mkExpr(ast::Expr::Kind::Binary, loc);
  e->op = std::move(op);
  e->args.push_back(std::move(l));
  e->args.push_back(std::move(r));
  return e;
}
inline ast::ExprPtr notExpr(ast::ExprPtr a, SourceLoc loc) {
  auto e = mkExpr(ast::Expr::Kind::Unary, loc);
  e->op = "!";
  e->args.push_back(std::move(a));
  return e;
}

}  // namespace hatp::hddl
