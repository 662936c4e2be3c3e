// The shared pickle interpreter (see pickle.h): one stack machine, one allow-list.
#include "traqpoint/util/pickle.h"

#include <cstring>
#include <iomanip>
#include <sstream>
#include <unordered_set>

#include "traqpoint/util/check.h"

namespace traqpoint {

namespace {

using Kind = PickleValue::Kind;

// Offset of the opcode being run, for errors thrown by hooks (one interpreter per thread at a
// time; hooks do not unpickle recursively).
thread_local const size_t* g_op_pos = nullptr;

}  // namespace

const std::vector<std::string>& PickleAllowList(PickleProfile profile) {
  // numpy.save of an object array: ndarray._reconstruct + BUILD, dtype objects, NumPy scalars
  // (numpy 1.x and 2.x module names), and _codecs.encode for protocol-2 bytes.
  static const std::vector<std::string> numpy = {
      "numpy.core.multiarray._reconstruct", "numpy._core.multiarray._reconstruct",
      "numpy.core.multiarray.scalar",       "numpy._core.multiarray.scalar",
      "numpy.ndarray",                      "numpy.dtype",
      "_codecs.encode",
  };
  // torch.save of a state dict (torch >= 1.6 zip format): tensors are strided views of typed
  // storages that the persistent ids name; OrderedDict holds them.
  static const std::vector<std::string> torch = {
      "collections.OrderedDict",   "torch._utils._rebuild_tensor_v2",
      "torch._utils._rebuild_parameter",
      "torch.FloatStorage",        "torch.DoubleStorage", "torch.HalfStorage",
      "torch.BFloat16Storage",     "torch.LongStorage",   "torch.IntStorage",
      "torch.ShortStorage",        "torch.CharStorage",   "torch.ByteStorage",
      "torch.BoolStorage",
  };
  return profile == PickleProfile::kTorchCheckpoint ? torch : numpy;
}

bool IsAllowedPickleGlobal(PickleProfile profile, const std::string& global) {
  for (const auto& g : PickleAllowList(profile))
    if (g == global) return true;
  return false;
}

PickleRef MakePickleValue(Kind kind) { return std::make_shared<PickleValue>(kind); }

void PickleFail(const std::string& where, const std::string& message) {
  if (g_op_pos) THROW_USER_ERROR(where, ": ", message, " (pickle byte ", *g_op_pos, ")");
  THROW_USER_ERROR(where, ": ", message);
}

void PickleDictSet(const PickleRef& dict, const PickleRef& key, const PickleRef& value) {
  THROW_CHECK(dict->kind == Kind::kDict, "PickleDictSet on a ", dict->TypeName());
  // Found through an index, so that many keys stay linear.
  if (key->kind == Kind::kStr || key->kind == Kind::kInt) {
    const std::string id = key->kind == Kind::kStr ? "s" + key->s : "i" + std::to_string(key->i);
    const auto [it, fresh] = dict->dict_index.emplace(id, dict->items.size());
    if (!fresh) {
      dict->items[it->second + 1] = value;
      return;
    }
  }
  dict->items.push_back(key);
  dict->items.push_back(value);
}

PickleValue::~PickleValue() {
  std::vector<PickleRef> todo;
  auto take = [&todo](PickleValue& v) {
    for (auto& x : v.items) todo.push_back(std::move(x));
    v.items.clear();
    if (v.state) todo.push_back(std::move(v.state));
    if (v.native && v.native.use_count() == 1) {
      if (auto* children = v.native->Children()) {
        for (auto& x : *children) todo.push_back(std::move(x));
        children->clear();
      }
    }
  };
  take(*this);
  while (!todo.empty()) {
    PickleRef v = std::move(todo.back());
    todo.pop_back();
    if (v && v.use_count() == 1) take(*v);  // its children are released here, not by it
  }
}

std::string PickleValue::TypeName() const {
  switch (kind) {
    case Kind::kNone: return "None";
    case Kind::kBool: return "bool";
    case Kind::kInt: return "int";
    case Kind::kFloat: return "float";
    case Kind::kStr: return "str";
    case Kind::kBytes: return "bytes";
    case Kind::kList: return "list of " + std::to_string(items.size());
    case Kind::kTuple: return "tuple of " + std::to_string(items.size());
    case Kind::kDict: return "dict of " + std::to_string(dict_size());
    case Kind::kGlobal: return "global " + s;
    case Kind::kObject: return "object " + s;
    case Kind::kNative: return native ? native->TypeName() : "native";
  }
  return "?";
}

namespace {

class Interpreter {
 public:
  Interpreter(const uint8_t* data, size_t size, const std::string& where, const PickleHooks& hooks)
      : data_(data), size_(size), where_(where), hooks_(hooks) {}

  PickleRef Run() {
    struct Scope {  // hooks' PickleFail reports the opcode offset
      const size_t* saved;
      explicit Scope(const size_t* p) : saved(g_op_pos) { g_op_pos = p; }
      ~Scope() { g_op_pos = saved; }
    } scope(&op_pos_);
    while (true) {
      op_pos_ = pos_;
      const uint8_t op = Byte();
      switch (op) {
        case 0x80: {  // PROTO
          const uint8_t proto = Byte();
          if (proto < 2 || proto > 5) Fail("unsupported pickle protocol " + std::to_string(proto));
          break;
        }
        case 0x95: Uint(8); break;  // FRAME: its length is only a read-ahead hint
        case '.': return Pop();     // STOP
        case '(': marks_.push_back(stack_.size()); break;  // MARK
        case ')': Push(MakePickleValue(Kind::kTuple)); break;  // EMPTY_TUPLE
        case ']': Push(MakePickleValue(Kind::kList)); break;   // EMPTY_LIST
        case '}': Push(MakePickleValue(Kind::kDict)); break;   // EMPTY_DICT
        case 'N': Push(MakePickleValue(Kind::kNone)); break;   // NONE
        case 0x88:
        case 0x89: {  // NEWTRUE / NEWFALSE
          auto v = MakePickleValue(Kind::kBool);
          v->b = op == 0x88;
          v->i = v->b;
          Push(v);
          break;
        }
        case 'J': PushInt(static_cast<int32_t>(Uint(4))); break;  // BININT
        case 'K': PushInt(Byte()); break;                         // BININT1
        case 'M': PushInt(static_cast<int64_t>(Uint(2))); break;  // BININT2
        case 0x8a: {  // LONG1: little-endian two's complement of n bytes
          const uint8_t n = Byte();
          if (n > 8) Fail("LONG1 integer of " + std::to_string(n) + " bytes overflows int64");
          const uint8_t* b = Take(n);
          uint64_t u = 0;
          for (int k = 0; k < n; ++k) u |= static_cast<uint64_t>(b[k]) << (8 * k);
          if (n > 0 && n < 8 && (b[n - 1] & 0x80)) u |= ~uint64_t{0} << (8 * n);
          PushInt(static_cast<int64_t>(u));
          break;
        }
        case 'G': {  // BINFLOAT: big-endian double
          const uint8_t* b = Take(8);
          uint64_t u = 0;
          for (int k = 0; k < 8; ++k) u = (u << 8) | b[k];
          auto v = MakePickleValue(Kind::kFloat);
          std::memcpy(&v->f, &u, 8);
          Push(v);
          break;
        }
        case 0x8c: PushString(Kind::kStr, Byte()); break;    // SHORT_BINUNICODE
        case 'X': PushString(Kind::kStr, Uint(4)); break;    // BINUNICODE
        case 0x8d: PushString(Kind::kStr, Uint(8)); break;   // BINUNICODE8
        case 'U': PushString(Kind::kBytes, Byte()); break;   // SHORT_BINSTRING (py2 str)
        case 'T': PushString(Kind::kBytes, Uint(4)); break;  // BINSTRING
        case 'C': PushString(Kind::kBytes, Byte()); break;   // SHORT_BINBYTES
        case 'B': PushString(Kind::kBytes, Uint(4)); break;  // BINBYTES
        case 0x8e: PushString(Kind::kBytes, Uint(8)); break; // BINBYTES8
        case 0x85:
        case 0x86:
        case 0x87: PushSequence(Kind::kTuple, PopN(op - 0x84)); break;  // TUPLE1..3
        case 't': PushSequence(Kind::kTuple, PopMark()); break;         // TUPLE
        case 'l': PushSequence(Kind::kList, PopMark()); break;          // LIST
        case 'd': {  // DICT from the key/value pairs above the mark
          auto kv = PopMark();
          auto d = MakePickleValue(Kind::kDict);
          SetItems(d, kv);
          Push(d);
          break;
        }
        case 'a': {  // APPEND
          PickleRef v = Pop();
          Append(Top(), {v});
          break;
        }
        case 'e': {  // APPENDS
          auto vs = PopMark();
          Append(Top(), vs);
          break;
        }
        case 's': {  // SETITEM
          PickleRef v = Pop(), k = Pop();
          SetItems(Top(), {k, v});
          break;
        }
        case 'u': {  // SETITEMS
          auto kv = PopMark();
          SetItems(Top(), kv);
          break;
        }
        case 'c': {  // GLOBAL "module\nname\n"
          const std::string module = Line();
          const std::string name = Line();
          Push(Global(module + "." + name));
          break;
        }
        case 0x93: {  // STACK_GLOBAL
          PickleRef name = Pop(), module = Pop();
          if (name->kind != Kind::kStr || module->kind != Kind::kStr)
            Fail("STACK_GLOBAL needs two strings");
          Push(Global(module->s + "." + name->s));
          break;
        }
        case 'R':     // REDUCE: callable(*args)
        case 0x81: {  // NEWOBJ: cls.__new__(cls, *args)
          PickleRef args = Pop(), callable = Pop();
          if (callable->kind != Kind::kGlobal)
            Fail(std::string(op == 'R' ? "REDUCE" : "NEWOBJ") + " on a " + callable->TypeName());
          if (args->kind != Kind::kTuple) Fail("call arguments are a " + args->TypeName());
          if (!hooks_.call) Fail("cannot call '" + callable->s + "'");
          PickleRef out = hooks_.call(callable->s, args, op == 0x81);
          if (!out) Fail("cannot call '" + callable->s + "'");
          Push(out);
          break;
        }
        case 'b': {  // BUILD
          PickleRef state = Pop();
          const PickleRef& obj = Top();
          if (Reaches(state, obj.get())) Fail("an object whose state contains itself (a cycle)");
          if (!hooks_.build) Fail("BUILD on a " + obj->TypeName());
          hooks_.build(obj, state);
          break;
        }
        case 'Q': {  // BINPERSID
          PickleRef pid = Pop();
          if (!hooks_.persistent_load) Fail("persistent ids are not allowed here");
          PickleRef out = hooks_.persistent_load(pid);
          if (!out) Fail("unresolved persistent id");
          Push(out);
          break;
        }
        case 'q': Memo(Byte()); break;                      // BINPUT
        case 'r': Memo(Uint(4)); break;                     // LONG_BINPUT
        case 0x94: Memo(memo_.size()); break;               // MEMOIZE
        case 'h': Push(Get(Byte())); break;                 // BINGET
        case 'j': Push(Get(Uint(4))); break;                // LONG_BINGET
        case '0': Pop(); break;                             // POP
        case '1': PopMark(); break;                         // POP_MARK
        case '2': Push(Top()); break;                       // DUP
        default: {
          std::ostringstream os;
          os << "unsupported pickle opcode 0x" << std::hex << std::setw(2) << std::setfill('0')
             << static_cast<int>(op);
          if (op >= 0x20 && op < 0x7f) os << " ('" << static_cast<char>(op) << "')";
          Fail(os.str());
        }
      }
    }
  }

 private:
  [[noreturn]] void Fail(const std::string& message) const { PickleFail(where_, message); }

  const uint8_t* Take(uint64_t n) {
    if (n > size_ - pos_) Fail("truncated pickle (" + std::to_string(n) + " bytes wanted)");
    const uint8_t* p = data_ + pos_;
    pos_ += n;
    return p;
  }
  uint8_t Byte() { return *Take(1); }
  uint64_t Uint(int n) {  // little endian
    const uint8_t* b = Take(n);
    uint64_t v = 0;
    for (int k = 0; k < n; ++k) v |= static_cast<uint64_t>(b[k]) << (8 * k);
    return v;
  }
  std::string Line() {
    const size_t start = pos_;
    while (pos_ < size_ && data_[pos_] != '\n') ++pos_;
    if (pos_ >= size_) Fail("truncated pickle (unterminated GLOBAL)");
    return std::string(reinterpret_cast<const char*>(data_ + start), pos_++ - start);
  }

  void Push(PickleRef v) { stack_.push_back(std::move(v)); }
  void PushInt(int64_t i) {
    auto v = MakePickleValue(Kind::kInt);
    v->i = i;
    Push(v);
  }
  void PushString(Kind kind, uint64_t n) {
    auto v = MakePickleValue(kind);
    const uint8_t* p = Take(n);
    v->s.assign(reinterpret_cast<const char*>(p), n);
    Push(v);
  }
  void PushSequence(Kind kind, std::vector<PickleRef> items) {
    auto v = MakePickleValue(kind);
    v->items = std::move(items);
    Push(v);
  }
  PickleRef Pop() {
    if (stack_.empty() || (!marks_.empty() && stack_.size() <= marks_.back()))
      Fail("pickle stack underflow");
    PickleRef v = std::move(stack_.back());
    stack_.pop_back();
    return v;
  }
  PickleRef& Top() {
    if (stack_.empty()) Fail("pickle stack underflow");
    return stack_.back();
  }
  std::vector<PickleRef> PopN(size_t n) {
    const size_t floor = marks_.empty() ? 0 : marks_.back();
    if (stack_.size() < floor + n) Fail("pickle stack underflow");
    std::vector<PickleRef> out(stack_.end() - n, stack_.end());
    stack_.resize(stack_.size() - n);
    return out;
  }
  std::vector<PickleRef> PopMark() {
    if (marks_.empty()) Fail("MARK missing");
    const size_t m = marks_.back();
    marks_.pop_back();
    std::vector<PickleRef> out(stack_.begin() + m, stack_.end());
    stack_.resize(m);
    return out;
  }
  // A map, not a vector indexed by the file's number: LONG_BINPUT 0xffffffff must not
  // allocate 4 G slots.
  void Memo(uint64_t idx) { memo_[idx] = Top(); }
  PickleRef Get(uint64_t idx) {
    const auto it = memo_.find(idx);
    if (it == memo_.end() || !it->second) Fail("memo index " + std::to_string(idx) + " unset");
    return it->second;
  }
  PickleRef Global(const std::string& name) {
    if (!IsAllowedPickleGlobal(hooks_.profile, name)) {
      Fail("unsupported Python global '" + name + "' " +
           (hooks_.profile == PickleProfile::kTorchCheckpoint
                ? "(a state dict holds only tensors, dicts, lists and numbers; save "
                  "model.state_dict() instead of objects)"
                : "(only NumPy arrays, dtypes, scalars and builtins are read)"));
    }
    auto v = MakePickleValue(Kind::kGlobal);
    v->s = name;
    return v;
  }

  // A container must never end up inside itself: shared ownership would never free the
  // cycle, and every reader that walks the values would follow it forever. Each value
  // inserted into a list, dict or object state is checked not to reach the container; the
  // walks are bounded in total so that a hostile graph cannot make the check quadratic.
  bool Reaches(const PickleRef& from, const PickleValue* target) {
    std::vector<const PickleValue*> todo{from.get()};
    std::unordered_set<const PickleValue*> seen;
    while (!todo.empty()) {
      const PickleValue* v = todo.back();
      todo.pop_back();
      if (!v) continue;
      if (v == target) return true;
      if (++cycle_check_visits_ > kMaxCycleCheckVisits)
        Fail("object graph too large (more than " + std::to_string(kMaxCycleCheckVisits) +
             " links checked)");
      std::vector<PickleRef>* children = v->native ? v->native->Children() : nullptr;
      if (v->items.empty() && !v->state && !children) continue;
      if (!seen.insert(v).second) continue;
      for (const auto& c : v->items) todo.push_back(c.get());
      if (v->state) todo.push_back(v->state.get());
      if (children)
        for (const auto& c : *children) todo.push_back(c.get());
    }
    return false;
  }
  void CheckNoCycle(const PickleRef& container, const std::vector<PickleRef>& xs) {
    for (const auto& x : xs)
      if (Reaches(x, container.get())) Fail("a container that contains itself (a cycle)");
  }
  void Append(const PickleRef& list, const std::vector<PickleRef>& xs) {
    if (list->kind != Kind::kList) Fail("APPEND(S) to a " + list->TypeName());
    CheckNoCycle(list, xs);
    list->items.insert(list->items.end(), xs.begin(), xs.end());
  }
  void SetItems(const PickleRef& dict, const std::vector<PickleRef>& kv) {
    if (dict->kind != Kind::kDict) Fail("SETITEM(S) on a " + dict->TypeName());
    if (kv.size() % 2) Fail("SETITEMS with an odd number of items");
    CheckNoCycle(dict, kv);
    for (size_t k = 0; k < kv.size(); k += 2) PickleDictSet(dict, kv[k], kv[k + 1]);
  }

  const uint8_t* data_;
  size_t size_;
  size_t pos_ = 0, op_pos_ = 0;
  const std::string& where_;
  const PickleHooks& hooks_;
  std::vector<PickleRef> stack_;
  std::vector<size_t> marks_;
  std::unordered_map<uint64_t, PickleRef> memo_;
  static constexpr int64_t kMaxCycleCheckVisits = 50'000'000;
  int64_t cycle_check_visits_ = 0;
};

}  // namespace

PickleRef Unpickle(const uint8_t* data, size_t size, const std::string& where,
                   const PickleHooks& hooks) {
  return Interpreter(data, size, where, hooks).Run();
}

}  // namespace traqpoint
