// The NumPy side of object-array pickles (see pickle.h). NumPy arrays arrive as
// numpy.core.multiarray._reconstruct + BUILD with the state
// (version, shape, dtype, is_fortran, raw bytes | list of objects); dtypes as numpy.dtype +
// BUILD (the state holds the byte order); scalars as numpy.core.multiarray.scalar(dtype, raw).
#include "traqpoint/data/pickle.h"

#include "traqpoint/util/check.h"

namespace traqpoint {
namespace {

using Kind = PickleValue::Kind;

// The name of an allowed global without its module ("_reconstruct", "dtype", ...).
std::string BaseName(const std::string& global) {
  const auto dot = global.rfind('.');
  return dot == std::string::npos ? global : global.substr(dot + 1);
}

class NumpyHooks {
 public:
  explicit NumpyHooks(std::string where) : where_(std::move(where)) {}

  PickleHooks Hooks() {
    PickleHooks h;
    h.profile = PickleProfile::kNumpyObjects;
    h.call = [this](const std::string& g, const PickleRef& args, bool) { return Call(g, args); };
    h.build = [this](const PickleRef& obj, const PickleRef& state) { Build(obj, state); };
    return h;
  }

 private:
  [[noreturn]] void Fail(const std::string& message) const {
    PickleFail(where_, "object array pickle: " + message);
  }

  PickleRef Call(const std::string& global, const PickleRef& args) {
    const auto& a = args->items;
    const std::string name = BaseName(global);
    if (name == "_reconstruct" || name == "ndarray") {
      auto v = MakePickleValue(Kind::kObject);
      v->s = "ndarray";  // filled in by its BUILD
      return v;
    }
    if (name == "dtype") {
      if (a.empty() || a[0]->kind != Kind::kStr) Fail("numpy.dtype without a type string");
      auto v = MakePickleValue(Kind::kObject);
      v->s = "dtype";
      v->items = {a[0]};
      return v;
    }
    if (name == "scalar") {  // a NumPy scalar: (dtype, raw bytes)
      if (a.size() != 2 || a[0]->kind != Kind::kObject || a[0]->s != "dtype" ||
          a[1]->kind != Kind::kBytes)
        Fail("numpy scalar with unexpected arguments");
      const NpyArray arr = NpyFromRaw(Descr(a[0]), {}, a[1]->s, where_);
      if (arr.dtype == NpyDtype::kFloat32 || arr.dtype == NpyDtype::kFloat64) {
        auto v = MakePickleValue(Kind::kFloat);
        v->f = arr.at(0);
        return v;
      }
      if (arr.dtype == NpyDtype::kBool) {
        auto v = MakePickleValue(Kind::kBool);
        v->b = arr.at(0) != 0;
        v->i = v->b;
        return v;
      }
      if (!arr.is_numeric()) Fail("numpy scalar of dtype " + arr.describe());
      auto v = MakePickleValue(Kind::kInt);
      v->i = static_cast<int64_t>(arr.at(0));
      return v;
    }
    if (name == "encode") {  // _codecs.encode(str, 'latin1'): protocol-2 bytes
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
      auto v = MakePickleValue(Kind::kBytes);
      v->s = std::move(out);
      return v;
    }
    Fail("cannot call '" + global + "'");
  }

  // "<f8"-style descr of a dtype object (its BUILD state holds the byte order).
  std::string Descr(const PickleRef& dtype) {
    std::string type = dtype->items.at(0)->s;  // "f8", "O8", "U7", "i8", "b1", ...
    if (type.empty()) Fail("numpy.dtype with an empty type string");
    char order = '<';
    const PickleRef& st = dtype->state;
    if (st && st->kind == Kind::kTuple && st->items.size() > 1 && st->items[1]->kind == Kind::kStr &&
        !st->items[1]->s.empty())
      order = st->items[1]->s[0];
    if (order == '=') order = '<';
    if (type == "b1" || type == "u1" || type == "i1" || type[0] == 'S' || type[0] == 'O')
      order = '|';
    return std::string(1, order) + type;
  }

  void Build(const PickleRef& obj, const PickleRef& state) {
    if (obj->kind != Kind::kObject) Fail("BUILD on a " + obj->TypeName());
    if (obj->s == "dtype") {
      obj->state = state;
      return;
    }
    if (obj->s != "ndarray") Fail("BUILD on an object of class " + obj->s);
    // (version, shape, dtype, is_fortran, data)
    const auto& st = state->items;
    if (state->kind != Kind::kTuple || st.size() != 5) Fail("ndarray state is not a 5-tuple");
    if (st[1]->kind != Kind::kTuple) Fail("ndarray shape is a " + st[1]->TypeName());
    std::vector<int64_t> shape;
    for (const auto& s : st[1]->items) {
      if (s->kind != Kind::kInt || s->i < 0) Fail("ndarray shape entry is not a size");
      shape.push_back(s->i);
    }
    const PickleRef& dtype = st[2];
    if (dtype->kind != Kind::kObject || dtype->s != "dtype") Fail("ndarray without a dtype");
    if (st[3]->kind == Kind::kBool && st[3]->b) {
      int64_t non_trivial = 0;
      for (int64_t s : shape) non_trivial += s > 1;
      if (non_trivial > 1) Fail("Fortran-order arrays are not supported");
    }
    const std::string descr = Descr(dtype);
    auto arr = std::make_shared<NpyArray>();
    if (descr[1] == 'O') {
      if (st[4]->kind != Kind::kList) Fail("object ndarray data is a " + st[4]->TypeName());
      arr->dtype = NpyDtype::kObject;
      arr->itemsize = 8;
      arr->shape = shape;
      arr->objects = st[4]->items;
      if (static_cast<int64_t>(arr->objects.size()) != arr->numel())
        Fail("object ndarray of " + std::to_string(arr->numel()) + " elements holds " +
             std::to_string(arr->objects.size()));
    } else {
      if (st[4]->kind != Kind::kBytes) Fail("ndarray data is a " + st[4]->TypeName());
      *arr = NpyFromRaw(descr, shape, st[4]->s, where_);
    }
    obj->kind = Kind::kNative;
    obj->native = std::make_shared<NpyPickleArray>(std::move(arr));
    obj->s.clear();
  }

  std::string where_;
};

}  // namespace

const NpyArray* AsNpyArray(const PyRef& v) {
  const auto* a = v ? v->As<NpyPickleArray>() : nullptr;
  return a ? a->array.get() : nullptr;
}

double PyNumber(const PyRef& v) {
  switch (v->kind) {
    case Kind::kInt: return static_cast<double>(v->i);
    case Kind::kFloat: return v->f;
    case Kind::kBool: return v->b ? 1.0 : 0.0;
    default: break;
  }
  if (const NpyArray* a = AsNpyArray(v); a && a->is_numeric() && a->numel() == 1) return a->at(0);
  THROW_USER_ERROR("expected a number, got a ", v->TypeName());
}

PyRef Unpickle(const std::string& data, size_t offset, const std::string& what) {
  if (offset > data.size()) THROW_USER_ERROR(what, ": object array pickle: truncated");
  NumpyHooks hooks(what);
  return Unpickle(reinterpret_cast<const uint8_t*>(data.data()) + offset, data.size() - offset,
                  what, hooks.Hooks());
}

}  // namespace traqpoint
