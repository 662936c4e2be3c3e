// Pickle reader for NumPy object arrays (see pickle.h). The opcodes are those of the pickle
// format specification (Python's Lib/pickletools.py documents each one); NumPy arrays arrive
// as numpy.core.multiarray._reconstruct + BUILD with the state
// (version, shape, dtype, is_fortran, raw bytes | list of objects).
#include "traqpoint/data/pickle.h"

#include <algorithm>
#include <cstring>
#include <map>
#include <unordered_set>

#include "traqpoint/util/check.h"

namespace traqpoint {
namespace {

using Kind = PyValue::Kind;

PyRef Make(Kind k) {
  auto v = std::make_shared<PyValue>();
  v->kind = k;
  return v;
}
PyRef MakeInt(int64_t i) {
  auto v = Make(Kind::kInt);
  v->i = i;
  return v;
}
PyRef MakeStr(Kind k, std::string s) {
  auto v = Make(k);
  v->s = std::move(s);
  return v;
}

// The globals NumPy pickles refer to (numpy 1.x and 2.x module names).
bool IsGlobal(const PyRef& v, const char* name) {
  if (v->kind != Kind::kGlobal) return false;
  for (const char* module : {"numpy.core.multiarray.", "numpy._core.multiarray.", "numpy.",
                             "_codecs.", "builtins.", "__builtin__."}) {
    if (v->s == std::string(module) + name) return true;
  }
  return false;
}

class Unpickler {
 public:
  Unpickler(const std::string& data, size_t pos, std::string what)
      : d_(data), pos_(pos), what_(std::move(what)) {}

  PyRef Run() {
    while (true) {
      const uint8_t op = Byte();
      switch (op) {
        case 0x80: Byte(); break;               // PROTO
        case 0x95: Bytes(8); break;             // FRAME (length: ignored, data follows inline)
        case '.': return Pop();                 // STOP
        case '(': marks_.push_back(stack_.size()); break;  // MARK
        case ')': Push(Make(Kind::kTuple)); break;          // EMPTY_TUPLE
        case ']': Push(Make(Kind::kList)); break;           // EMPTY_LIST
        case '}': Push(Make(Kind::kDict)); break;           // EMPTY_DICT
        case 't': PushSeq(Kind::kTuple, PopMark()); break;  // TUPLE
        case 'l': PushSeq(Kind::kList, PopMark()); break;   // LIST
        case 'd': PushSeq(Kind::kDict, PopMark()); break;   // DICT
        case 0x85: PushSeq(Kind::kTuple, PopN(1)); break;   // TUPLE1
        case 0x86: PushSeq(Kind::kTuple, PopN(2)); break;   // TUPLE2
        case 0x87: PushSeq(Kind::kTuple, PopN(3)); break;   // TUPLE3
        case 'a': {                                         // APPEND
          PyRef x = Pop();
          Insert(Top(), {x});
          break;
        }
        case 'e':                                           // APPENDS
        case 'u': {                                         // SETITEMS
          auto xs = PopMark();
          Insert(Top(), xs);
          break;
        }
        case 's': {                                         // SETITEM
          PyRef v = Pop(), k = Pop();
          Insert(Top(), {k, v});
          break;
        }
        case 'N': Push(Make(Kind::kNone)); break;
        case 0x88:
        case 0x89: {                                        // NEWTRUE / NEWFALSE
          auto v = Make(Kind::kBool);
          v->b = op == 0x88;
          Push(v);
          break;
        }
        case 'J': Push(MakeInt(static_cast<int32_t>(Le(4)))); break;  // BININT
        case 'K': Push(MakeInt(Byte())); break;                       // BININT1
        case 'M': Push(MakeInt(static_cast<int64_t>(Le(2)))); break;  // BININT2
        case 0x8a: {                                                  // LONG1
          const int n = Byte();
          if (n > 8) Fail("LONG1 integer of ", n, " bytes");
          const std::string b = Bytes(n);
          int64_t v = 0;
          for (int k = 0; k < n; ++k) v |= static_cast<int64_t>(static_cast<uint8_t>(b[k])) << (8 * k);
          if (n > 0 && n < 8 && (static_cast<uint8_t>(b[n - 1]) & 0x80)) v -= int64_t(1) << (8 * n);
          Push(MakeInt(v));
          break;
        }
        case 'G': {                                                   // BINFLOAT (big endian)
          const std::string b = Bytes(8);
          uint64_t u = 0;
          for (int k = 0; k < 8; ++k) u = (u << 8) | static_cast<uint8_t>(b[k]);
          auto v = Make(Kind::kFloat);
          std::memcpy(&v->f, &u, 8);
          Push(v);
          break;
        }
        case 0x8c: Push(MakeStr(Kind::kStr, Bytes(Byte()))); break;   // SHORT_BINUNICODE
        case 'X': Push(MakeStr(Kind::kStr, Bytes(Le(4)))); break;     // BINUNICODE
        case 0x8d: Push(MakeStr(Kind::kStr, Bytes(Le(8)))); break;    // BINUNICODE8
        case 'U': Push(MakeStr(Kind::kBytes, Bytes(Byte()))); break;  // SHORT_BINSTRING
        case 'T': Push(MakeStr(Kind::kBytes, Bytes(Le(4)))); break;   // BINSTRING
        case 'C': Push(MakeStr(Kind::kBytes, Bytes(Byte()))); break;  // SHORT_BINBYTES
        case 'B': Push(MakeStr(Kind::kBytes, Bytes(Le(4)))); break;   // BINBYTES
        case 0x8e: Push(MakeStr(Kind::kBytes, Bytes(Le(8)))); break;  // BINBYTES8
        case 'c': {                                                   // GLOBAL
          const std::string module = Line(), name = Line();
          Push(MakeStr(Kind::kGlobal, module + "." + name));
          break;
        }
        case 0x93: {                                                  // STACK_GLOBAL
          PyRef name = Pop(), module = Pop();
          Push(MakeStr(Kind::kGlobal, module->s + "." + name->s));
          break;
        }
        case 'R': {                                                   // REDUCE
          PyRef args = Pop(), fn = Pop();
          Push(Reduce(fn, args));
          break;
        }
        case 0x81: {                                                  // NEWOBJ
          PyRef args = Pop(), cls = Pop();
          Push(Reduce(cls, args));
          break;
        }
        case 'b': {                                                   // BUILD
          PyRef state = Pop();
          Build(Top(), state);
          break;
        }
        case 'q': memo_[Byte()] = Top(); break;                      // BINPUT
        case 'r': memo_[Le(4)] = Top(); break;                       // LONG_BINPUT
        case 0x94: memo_[memo_.size()] = Top(); break;               // MEMOIZE
        case 'h': Push(Memo(Byte())); break;                         // BINGET
        case 'j': Push(Memo(Le(4))); break;                          // LONG_BINGET
        case '0': Pop(); break;                                      // POP
        case '1': PopMark(); break;                                  // POP_MARK
        case '2': Push(Top()); break;                                // DUP
        default: {
          char hex[8];
          std::snprintf(hex, sizeof(hex), "0x%02x", op);
          Fail("unsupported pickle opcode ", hex, " at byte ", pos_ - 1);
        }
      }
    }
  }

 private:
  template <typename... Args>
  [[noreturn]] void Fail(const Args&... args) const {
    THROW_USER_ERROR(what_, ": object array pickle: ", args...);
  }
  uint8_t Byte() {
    if (pos_ >= d_.size()) Fail("truncated");
    return static_cast<uint8_t>(d_[pos_++]);
  }
  std::string Bytes(uint64_t n) {
    if (n > d_.size() - pos_) Fail("truncated (", n, " bytes wanted at byte ", pos_, ")");
    std::string s = d_.substr(pos_, n);
    pos_ += n;
    return s;
  }
  uint64_t Le(int n) {
    const std::string b = Bytes(n);
    uint64_t v = 0;
    for (int k = 0; k < n; ++k) v |= static_cast<uint64_t>(static_cast<uint8_t>(b[k])) << (8 * k);
    return v;
  }
  std::string Line() {
    const size_t end = d_.find('\n', pos_);
    if (end == std::string::npos) Fail("truncated GLOBAL");
    std::string s = d_.substr(pos_, end - pos_);
    pos_ = end + 1;
    return s;
  }
  void Push(PyRef v) { stack_.push_back(std::move(v)); }
  PyRef Pop() {
    if (stack_.empty() || (!marks_.empty() && stack_.size() <= marks_.back())) Fail("stack underflow");
    PyRef v = stack_.back();
    stack_.pop_back();
    return v;
  }
  PyRef& Top() {
    if (stack_.empty()) Fail("stack underflow");
    return stack_.back();
  }
  std::vector<PyRef> PopN(size_t n) {
    if (stack_.size() < n) Fail("stack underflow");
    std::vector<PyRef> out(stack_.end() - n, stack_.end());
    stack_.resize(stack_.size() - n);
    return out;
  }
  std::vector<PyRef> PopMark() {
    if (marks_.empty()) Fail("MARK expected");
    const size_t m = marks_.back();
    marks_.pop_back();
    std::vector<PyRef> out(stack_.begin() + m, stack_.end());
    stack_.resize(m);
    return out;
  }
  void PushSeq(Kind k, std::vector<PyRef> items) {
    auto v = Make(k);
    v->items = std::move(items);
    Push(v);
  }
  PyRef Memo(uint64_t k) {
    auto it = memo_.find(k);
    if (it == memo_.end()) Fail("memo key ", k, " not set");
    return it->second;
  }

  // Calls of the globals NumPy uses.
  PyRef Reduce(const PyRef& fn, const PyRef& args) {
    if (args->kind != Kind::kTuple) Fail("REDUCE arguments are a ", args->TypeName());
    const auto& a = args->items;
    if (IsGlobal(fn, "_reconstruct") || IsGlobal(fn, "ndarray")) {
      auto v = Make(Kind::kObject);
      v->s = "ndarray";
      return v;
    }
    if (IsGlobal(fn, "dtype")) {
      if (a.empty() || a[0]->kind != Kind::kStr) Fail("numpy.dtype without a type string");
      auto v = Make(Kind::kObject);
      v->s = "dtype";
      v->items = {a[0]};
      return v;
    }
    if (IsGlobal(fn, "scalar")) {  // a NumPy scalar: (dtype, raw bytes)
      if (a.size() != 2 || a[0]->s != "dtype" || a[1]->kind != Kind::kBytes)
        Fail("numpy scalar with unexpected arguments");
      const NpyArray arr = NpyFromRaw(Descr(a[0]), {}, a[1]->s, what_);
      if (arr.dtype == NpyDtype::kFloat32 || arr.dtype == NpyDtype::kFloat64) {
        auto v = Make(Kind::kFloat);
        v->f = arr.at(0);
        return v;
      }
      if (arr.dtype == NpyDtype::kBool) {
        auto v = Make(Kind::kBool);
        v->b = arr.at(0) != 0;
        return v;
      }
      return MakeInt(static_cast<int64_t>(arr.at(0)));
    }
    if (IsGlobal(fn, "encode")) {  // _codecs.encode(str, 'latin1'): protocol-2 bytes
      if (a.empty() || a[0]->kind != Kind::kStr) Fail("_codecs.encode of a non-string");
      std::string out;
      const std::string& s = a[0]->s;
      for (size_t k = 0; k < s.size(); ++k) {
        const uint8_t c = static_cast<uint8_t>(s[k]);
        if (c < 0x80) {
          out.push_back(static_cast<char>(c));
        } else if ((c & 0xE0) == 0xC0 && k + 1 < s.size()) {
          out.push_back(static_cast<char>(((c & 0x1F) << 6) | (static_cast<uint8_t>(s[++k]) & 0x3F)));
        } else {
          Fail("_codecs.encode: code point above 255");
        }
      }
      return MakeStr(Kind::kBytes, out);
    }
    Fail("unsupported global '", fn->s, "' (only NumPy arrays, scalars and builtins are read)");
  }

  // "<f8"-style descr of a dtype object (its BUILD state holds the byte order).
  std::string Descr(const PyRef& dtype) {
    std::string type = dtype->items.at(0)->s;  // "f8", "O8", "U7", "i8", "b1", ...
    char order = '<';
    if (dtype->state && dtype->state->kind == Kind::kTuple && dtype->state->items.size() > 1 &&
        dtype->state->items[1]->kind == Kind::kStr && !dtype->state->items[1]->s.empty())
      order = dtype->state->items[1]->s[0];
    if (order == '=') order = '<';
    if (type == "b1" || type == "u1" || type == "i1" || type[0] == 'S' || type[0] == 'O')
      order = '|';
    return std::string(1, order) + type;
  }

  // A container must never end up inside itself: shared ownership would never free the
  // cycle, and every reader that walks the values would follow it forever. So each value
  // inserted into a list, dict or object state is checked not to reach the container. The
  // walks are bounded in total, so that a hostile graph cannot make the check quadratic.
  bool Reaches(const PyRef& from, const PyValue* target) {
    std::vector<const PyValue*> todo{from.get()};
    std::unordered_set<const PyValue*> seen;
    while (!todo.empty()) {
      const PyValue* v = todo.back();
      todo.pop_back();
      if (!v) continue;
      if (v == target) return true;
      if (++cycle_check_visits_ > kMaxCycleCheckVisits)
        Fail("object graph too large (more than ", kMaxCycleCheckVisits, " links checked)");
      if (v->items.empty() && !v->state && !v->array) continue;
      if (!seen.insert(v).second) continue;
      for (const auto& c : v->items) todo.push_back(c.get());
      if (v->state) todo.push_back(v->state.get());
      if (v->array)
        for (const auto& o : v->array->objects) todo.push_back(o.get());
    }
    return false;
  }

  void Insert(const PyRef& container, const std::vector<PyRef>& xs) {
    for (const auto& x : xs)
      if (Reaches(x, container.get())) Fail("a container that contains itself (a cycle)");
    container->items.insert(container->items.end(), xs.begin(), xs.end());
  }

  void Build(const PyRef& obj, const PyRef& state) {
    if (obj->kind != Kind::kObject) Fail("BUILD on a ", obj->TypeName());
    if (Reaches(state, obj.get())) Fail("an object whose state contains itself (a cycle)");
    if (obj->s == "dtype") {
      obj->state = state;
      return;
    }
    if (obj->s != "ndarray") Fail("BUILD on an object of class ", obj->s);
    // (version, shape, dtype, is_fortran, data)
    const auto& st = state->items;
    if (state->kind != Kind::kTuple || st.size() != 5) Fail("ndarray state is not a 5-tuple");
    std::vector<int64_t> shape;
    for (const auto& s : st[1]->items) shape.push_back(s->i);
    const PyRef& dtype = st[2];
    if (dtype->kind != Kind::kObject || dtype->s != "dtype") Fail("ndarray without a dtype");
    if (st[3]->kind == Kind::kBool && st[3]->b) {
      int64_t non_trivial = 0;
      for (int64_t s : shape) non_trivial += s > 1;
      if (non_trivial > 1) Fail("Fortran-order arrays are not supported");
    }
    const std::string descr = Descr(dtype);
    auto arr = std::make_shared<NpyArray>();
    if (descr[1] == 'O') {
      if (st[4]->kind != Kind::kList) Fail("object ndarray data is a ", st[4]->TypeName());
      arr->dtype = NpyDtype::kObject;
      arr->itemsize = 8;
      arr->shape = shape;
      arr->objects = st[4]->items;
      if (static_cast<int64_t>(arr->objects.size()) != arr->numel())
        Fail("object ndarray of ", arr->numel(), " elements holds ", arr->objects.size());
    } else {
      if (st[4]->kind != Kind::kBytes) Fail("ndarray data is a ", st[4]->TypeName());
      *arr = NpyFromRaw(descr, shape, st[4]->s, what_);
    }
    obj->kind = Kind::kArray;
    obj->array = arr;
    obj->s.clear();
  }

  const std::string& d_;
  size_t pos_;
  std::string what_;
  std::vector<PyRef> stack_;
  std::vector<size_t> marks_;
  std::map<uint64_t, PyRef> memo_;
  static constexpr int64_t kMaxCycleCheckVisits = 50'000'000;
  int64_t cycle_check_visits_ = 0;
};

}  // namespace

PyValue::~PyValue() {
  std::vector<PyRef> todo;
  auto take = [&todo](PyValue& v) {
    for (auto& x : v.items) todo.push_back(std::move(x));
    v.items.clear();
    if (v.state) todo.push_back(std::move(v.state));
    if (v.array && v.array.use_count() == 1) {
      for (auto& x : v.array->objects) todo.push_back(std::move(x));
      v.array->objects.clear();
    }
  };
  take(*this);
  while (!todo.empty()) {
    PyRef v = std::move(todo.back());
    todo.pop_back();
    if (v && v.use_count() == 1) take(*v);
  }
}

double PyValue::number() const {
  switch (kind) {
    case Kind::kInt: return static_cast<double>(i);
    case Kind::kFloat: return f;
    case Kind::kBool: return b ? 1.0 : 0.0;
    case Kind::kArray:
      if (array->is_numeric() && array->numel() == 1) return array->at(0);
      break;
    default: break;
  }
  THROW_USER_ERROR("expected a number, got a ", TypeName());
}

std::string PyValue::TypeName() const {
  switch (kind) {
    case Kind::kNone: return "None";
    case Kind::kBool: return "bool";
    case Kind::kInt: return "int";
    case Kind::kFloat: return "float";
    case Kind::kStr: return "str";
    case Kind::kBytes: return "bytes";
    case Kind::kList: return "list of " + std::to_string(items.size());
    case Kind::kTuple: return "tuple of " + std::to_string(items.size());
    case Kind::kDict: return "dict";
    case Kind::kArray: return "ndarray " + array->describe();
    case Kind::kGlobal: return "global " + s;
    case Kind::kObject: return "object " + s;
  }
  return "?";
}

PyRef Unpickle(const std::string& data, size_t offset, const std::string& what) {
  return Unpickler(data, offset, what).Run();
}

}  // namespace traqpoint
