#include "nmpcm/campaign/expr.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <initializer_list>

namespace nmpcm::campaign {

using nlohmann::json;

struct ExprNode {
  enum class Kind { kLiteral, kName, kUnary, kBinary, kCall } kind = Kind::kLiteral;
  json literal;      // kLiteral
  std::string text;  // kName: the path; kUnary/kBinary: the operator; kCall: the function
  std::vector<std::shared_ptr<const ExprNode>> args;  // operands / arguments
};

namespace {

using NodeP = std::shared_ptr<const ExprNode>;

struct Token {
  enum class Kind { kNumber, kString, kIdent, kOp, kEnd } kind = Kind::kEnd;
  std::string text;
  double number = 0;
  size_t pos = 0;
};

class Parser {
 public:
  explicit Parser(const std::string& text) : text_(text) { lex(); }

  NodeP parse() {
    NodeP n = parse_or();
    if (peek().kind != Token::Kind::kEnd) fail("unexpected '" + peek().text + "'");
    return n;
  }

 private:
  [[noreturn]] void fail(const std::string& why) const {
    throw ExprError("expression '" + text_ + "': " + why + " at position " +
                    std::to_string(peek().pos + 1));
  }

  void lex() {
    size_t i = 0;
    const std::string& s = text_;
    while (i < s.size()) {
      const char c = s[i];
      if (std::isspace(static_cast<unsigned char>(c))) {
        ++i;
        continue;
      }
      Token t;
      t.pos = i;
      if (std::isdigit(static_cast<unsigned char>(c)) ||
          (c == '.' && i + 1 < s.size() && std::isdigit(static_cast<unsigned char>(s[i + 1])))) {
        char* end = nullptr;
        t.number = std::strtod(s.c_str() + i, &end);
        const size_t n = static_cast<size_t>(end - (s.c_str() + i));
        t.kind = Token::Kind::kNumber;
        t.text = s.substr(i, n);
        i += n;
      } else if (c == '"' || c == '\'') {
        const size_t close = s.find(c, i + 1);
        if (close == std::string::npos) {
          tokens_.push_back(t);
          pos_ = tokens_.size() - 1;
          fail("unterminated string");
        }
        t.kind = Token::Kind::kString;
        t.text = s.substr(i + 1, close - i - 1);
        i = close + 1;
      } else if (std::isalpha(static_cast<unsigned char>(c)) || c == '_') {
        // A name: identifiers joined by '.', with [INT] indices.
        size_t j = i;
        while (j < s.size()) {
          const char d = s[j];
          if (std::isalnum(static_cast<unsigned char>(d)) || d == '_' || d == '.') {
            ++j;
          } else if (d == '[') {
            const size_t close = s.find(']', j);
            if (close == std::string::npos) break;
            j = close + 1;
          } else {
            break;
          }
        }
        t.kind = Token::Kind::kIdent;
        t.text = s.substr(i, j - i);
        i = j;
      } else {
        static const char* two[] = {"<=", ">=", "==", "!=", "&&", "||"};
        t.kind = Token::Kind::kOp;
        for (const char* op : two) {
          if (s.compare(i, 2, op) == 0) t.text = op;
        }
        if (t.text.empty()) {
          if (std::string("<>+-*/(),!").find(c) == std::string::npos) {
            tokens_.push_back(t);
            pos_ = tokens_.size() - 1;
            t.text = std::string(1, c);
            fail(std::string("unexpected character '") + c + "'");
          }
          t.text = std::string(1, c);
        }
        i += t.text.size();
        if (t.text == "&&") t.text = "and";
        if (t.text == "||") t.text = "or";
        if (t.text == "!") t.text = "not";
      }
      tokens_.push_back(t);
    }
    Token end;
    end.pos = s.size();
    end.text = "end";
    tokens_.push_back(end);
    pos_ = 0;
  }

  const Token& peek() const { return tokens_[pos_]; }
  Token next() { return tokens_[pos_ < tokens_.size() - 1 ? pos_++ : pos_]; }
  bool is_word(const char* w) const {
    const Token& t = peek();
    return (t.kind == Token::Kind::kIdent || t.kind == Token::Kind::kOp) && t.text == w;
  }
  bool is_op(const char* op) const { return peek().kind == Token::Kind::kOp && peek().text == op; }

  static NodeP make(ExprNode::Kind k, std::string text, std::vector<NodeP> args) {
    auto n = std::make_shared<ExprNode>();
    n->kind = k;
    n->text = std::move(text);
    n->args = std::move(args);
    return n;
  }

  // A left-associative chain of the operators ops over the next level down.
  NodeP chain(std::initializer_list<const char*> ops, NodeP (Parser::*next_level)()) {
    NodeP l = (this->*next_level)();
    while (true) {
      const char* op = nullptr;
      for (const char* o : ops) {
        if (is_word(o)) op = o;
      }
      if (!op) return l;
      next();
      l = make(ExprNode::Kind::kBinary, op, {l, (this->*next_level)()});
    }
  }
  NodeP parse_or() { return chain({"or"}, &Parser::parse_and); }
  NodeP parse_and() { return chain({"and"}, &Parser::parse_not); }
  // A prefix operator (repeatable) over the next level down.
  NodeP prefix(const char* op, NodeP (Parser::*self)(), NodeP (Parser::*next_level)()) {
    if (!is_word(op)) return (this->*next_level)();
    next();
    return make(ExprNode::Kind::kUnary, op, {(this->*self)()});
  }
  NodeP parse_not() { return prefix("not", &Parser::parse_not, &Parser::parse_cmp); }
  NodeP parse_cmp() {
    NodeP l = parse_sum();
    for (const char* op : {"<=", ">=", "==", "!=", "<", ">"}) {
      if (is_op(op)) {
        next();
        NodeP r = parse_sum();
        for (const char* op2 : {"<=", ">=", "==", "!=", "<", ">"}) {
          if (is_op(op2)) fail("comparisons do not chain; use 'and'");
        }
        return make(ExprNode::Kind::kBinary, op, {l, r});
      }
    }
    return l;
  }
  NodeP parse_sum() { return chain({"+", "-"}, &Parser::parse_prod); }
  NodeP parse_prod() { return chain({"*", "/"}, &Parser::parse_unary); }
  NodeP parse_unary() { return prefix("-", &Parser::parse_unary, &Parser::parse_atom); }
  NodeP parse_atom() {
    const Token& t = peek();
    if (t.kind == Token::Kind::kNumber) {
      auto n = std::make_shared<ExprNode>();
      n->literal = next().number;
      return n;
    }
    if (t.kind == Token::Kind::kString) {
      auto n = std::make_shared<ExprNode>();
      n->literal = next().text;
      return n;
    }
    if (is_op("(")) {
      next();
      NodeP e = parse_or();
      if (!is_op(")")) fail("expected ')'");
      next();
      return e;
    }
    if (t.kind == Token::Kind::kIdent) {
      if (t.text == "and" || t.text == "or" || t.text == "not")
        fail("'" + t.text + "' needs an operand before it");
      const Token name = next();
      if (name.text == "true" || name.text == "false" || name.text == "null") {
        auto n = std::make_shared<ExprNode>();
        n->literal = name.text == "null" ? json(nullptr) : json(name.text == "true");
        return n;
      }
      if (name.text.back() == '.' || name.text.find("..") != std::string::npos)
        fail("bad name '" + name.text + "'");
      if (is_op("(")) {
        next();
        std::vector<NodeP> args;
        if (!is_op(")")) {
          args.push_back(parse_or());
          while (is_op(",")) {
            next();
            args.push_back(parse_or());
          }
        }
        if (!is_op(")")) fail("expected ')' after the arguments of " + name.text);
        next();
        return make(ExprNode::Kind::kCall, name.text, std::move(args));
      }
      return make(ExprNode::Kind::kName, name.text, {});
    }
    if (t.kind == Token::Kind::kEnd) fail("unexpected end");
    fail("unexpected '" + t.text + "'");
  }

  std::string text_;
  std::vector<Token> tokens_;
  size_t pos_ = 0;
};

std::string show(const json& v) {
  return v.is_string() ? "\"" + v.get<std::string>() + "\"" : v.dump();
}

double number(const json& v, const std::string& what) {
  if (v.is_number()) return v.get<double>();
  if (v.is_boolean()) return v.get<bool>() ? 1.0 : 0.0;
  if (v.is_null()) throw EvalError(what + " is null");
  throw EvalError(what + " is " + show(v) + ", not a number");
}

bool truth(const json& v, const std::string& what) {
  if (v.is_boolean()) return v.get<bool>();
  if (v.is_number()) return v.get<double>() != 0.0;
  if (v.is_null()) throw EvalError(what + " is null");
  throw EvalError(what + " is " + show(v) + ", not true/false");
}

// How a node reads in messages.
std::string describe(const ExprNode& n) {
  switch (n.kind) {
    case ExprNode::Kind::kLiteral:
      return show(n.literal);
    case ExprNode::Kind::kName:
      return n.text;
    case ExprNode::Kind::kCall:
      return n.text + "(...)";
    case ExprNode::Kind::kUnary:
      return n.text + " " + describe(*n.args[0]);
    case ExprNode::Kind::kBinary:
      return "(" + describe(*n.args[0]) + " " + n.text + " " + describe(*n.args[1]) + ")";
  }
  return "?";
}

json eval_node(const ExprNode& n, const ExprContext& ctx) {
  switch (n.kind) {
    case ExprNode::Kind::kLiteral:
      return n.literal;
    case ExprNode::Kind::kName:
      return ctx.name(n.text);
    case ExprNode::Kind::kUnary: {
      const json v = eval_node(*n.args[0], ctx);
      if (n.text == "not") return !truth(v, describe(*n.args[0]));
      return -number(v, describe(*n.args[0]));
    }
    case ExprNode::Kind::kBinary: {
      const std::string& op = n.text;
      if (op == "and" || op == "or") {
        // Both sides are evaluated so that an unknown name is reported even when the other decides.
        const bool l = truth(eval_node(*n.args[0], ctx), describe(*n.args[0]));
        const bool r = truth(eval_node(*n.args[1], ctx), describe(*n.args[1]));
        return op == "and" ? (l && r) : (l || r);
      }
      const json a = eval_node(*n.args[0], ctx);
      const json b = eval_node(*n.args[1], ctx);
      if (op == "==" || op == "!=") {
        bool eq;
        if (a.is_number() && b.is_number()) {
          eq = a.get<double>() == b.get<double>();
        } else if ((a.is_string() && b.is_string()) || (a.is_boolean() && b.is_boolean()) ||
                   (a.is_null() && b.is_null())) {
          eq = a == b;
        } else if (a.is_null() || b.is_null()) {
          throw EvalError((a.is_null() ? describe(*n.args[0]) : describe(*n.args[1])) + " is null");
        } else if ((a.is_boolean() && b.is_number()) || (a.is_number() && b.is_boolean())) {
          eq = number(a, "") == number(b, "");
        } else {
          throw EvalError("cannot compare " + show(a) + " with " + show(b));
        }
        return op == "==" ? eq : !eq;
      }
      const double x = number(a, describe(*n.args[0]));
      const double y = number(b, describe(*n.args[1]));
      if (op == "<") return x < y;
      if (op == "<=") return x <= y;
      if (op == ">") return x > y;
      if (op == ">=") return x >= y;
      if (op == "+") return x + y;
      if (op == "-") return x - y;
      if (op == "*") return x * y;
      if (op == "/") {
        if (y == 0) throw EvalError("division by zero in " + describe(n));
        return x / y;
      }
      throw EvalError("unknown operator " + op);
    }
    case ExprNode::Kind::kCall: {
      static const char* math1[] = {"abs", "sqrt", "sin", "cos", "sind", "cosd"};
      const std::string& fn = n.text;
      const bool is_math1 = std::find_if(std::begin(math1), std::end(math1),
                                         [&](const char* m) { return fn == m; }) != std::end(math1);
      if (is_math1) {
        if (n.args.size() != 1) throw EvalError(fn + "() takes one argument");
        const double x = number(eval_node(*n.args[0], ctx), describe(*n.args[0]));
        constexpr double kDeg = 3.14159265358979323846 / 180.0;
        if (fn == "abs") return std::fabs(x);
        if (fn == "sqrt") return std::sqrt(x);
        if (fn == "sin") return std::sin(x);
        if (fn == "cos") return std::cos(x);
        if (fn == "sind") return std::sin(x * kDeg);
        return std::cos(x * kDeg);
      }
      if ((fn == "min" || fn == "max") && n.args.size() >= 2) {
        double r = number(eval_node(*n.args[0], ctx), describe(*n.args[0]));
        for (size_t i = 1; i < n.args.size(); ++i) {
          const double v = number(eval_node(*n.args[i], ctx), describe(*n.args[i]));
          r = fn == "min" ? std::min(r, v) : std::max(r, v);
        }
        return r;
      }
      if (n.args.size() != 1 || n.args[0]->kind != ExprNode::Kind::kName) {
        throw EvalError(fn + "() takes the name of a figure, e.g. " + fn + "(tracking.ise)");
      }
      return ctx.call(fn, n.args[0]->text);
    }
  }
  return nullptr;
}

void collect_names(const ExprNode& n, std::vector<std::string>& out) {
  if (n.kind == ExprNode::Kind::kName && std::find(out.begin(), out.end(), n.text) == out.end())
    out.push_back(n.text);
  for (const auto& a : n.args) collect_names(*a, out);
}

}  // namespace

json ExprContext::call(const std::string& fn, const std::string& /*arg_name*/) const {
  throw EvalError("unknown function '" + fn + "'");
}

Expr Expr::parse(const std::string& text) {
  Expr e;
  e.text_ = text;
  e.root_ = Parser(text).parse();
  return e;
}

json Expr::eval(const ExprContext& ctx) const {
  if (!root_) throw EvalError("empty expression");
  return eval_node(*root_, ctx);
}

bool Expr::test(const ExprContext& ctx) const {
  return truth(eval(ctx), "'" + text_ + "'");
}

std::vector<std::string> Expr::names() const {
  std::vector<std::string> out;
  if (root_) collect_names(*root_, out);
  return out;
}

}  // namespace nmpcm::campaign
