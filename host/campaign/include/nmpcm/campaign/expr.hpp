// The campaign's small expression language: pass criteria over a run's
// report.json, campaign gates over the runs, and derived parameters.
//
//   expr  := or ;  or := and ('or' and)* ;  and := not ('and' not)* ;  not := 'not' not | cmp
//   cmp   := sum (('<' | '<=' | '>' | '>=' | '==' | '!=') sum)?
//   sum   := prod (('+' | '-') prod)* ;  prod := unary (('*' | '/') unary)* ;  unary := '-' unary |
//   atom atom  := NUMBER | "STRING" | 'STRING' | true | false | null | '(' expr ')' | NAME | FN '('
//   expr, ... ')' NAME  := IDENT ('.' IDENT | '[' INT ']')*      e.g. tracking.ise,
//   tracking.u_max[0]
//
// Names are resolved by the caller (a report.json path, a parameter). Functions:
// abs, sqrt, min, max, sin, cos (radians), sind, cosd (degrees); any other
// function name is passed, with its argument's name unevaluated, to the
// context (the gates' aggregates p50(NAME), mean(NAME), ...).
//
// Syntax errors throw ExprError at parse time (a bad spec). A name that does
// not resolve, a null or a type mismatch throws EvalError at evaluation: the
// criterion fails for that run and EvalError's message is the reason.
#pragma once

#include <nlohmann/json.hpp>

#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace nmpcm::campaign {

// A syntax error: the message names the expression and the position.
class ExprError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// An evaluation failure (unknown name, null figure, type mismatch).
class EvalError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct ExprNode;

// What a name or an unknown function means; supplied by the caller.
class ExprContext {
 public:
  virtual ~ExprContext() = default;
  // The value of NAME; throw EvalError("unknown figure 'NAME'") when absent.
  virtual nlohmann::json name(const std::string& path) const = 0;
  // FN(NAME) for a function the language does not know; default: EvalError.
  virtual nlohmann::json call(const std::string& fn, const std::string& arg_name) const;
};

// A parsed expression (immutable, cheap to copy).
class Expr {
 public:
  Expr() = default;
  // Parses text; throws ExprError.
  static Expr parse(const std::string& text);

  // Evaluates; throws EvalError.
  nlohmann::json eval(const ExprContext& ctx) const;
  // eval() as a truth value: booleans, or numbers (non-zero is true); else EvalError.
  bool test(const ExprContext& ctx) const;

  const std::string& text() const { return text_; }
  bool empty() const { return !root_; }
  // Every NAME the expression refers to (functions' arguments included), in order, without repeats.
  std::vector<std::string> names() const;

 private:
  std::string text_;
  std::shared_ptr<const ExprNode> root_;
};

}  // namespace nmpcm::campaign
