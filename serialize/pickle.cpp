#include "serialize/pickle.h"

#include <algorithm>
#include <cstring>
#include <map>
#include <unordered_map>

#include "util/error.h"

namespace tulip::pickle {

Value Node::get(const std::string& key) const {
  if (kind != Kind::dict) return nullptr;
  for (auto& [k, v] : entries)
    if (k && k->kind == Kind::string && k->s == key) return v;
  return nullptr;
}

const Node* Node::attributes() const {
  if (kind == Kind::dict) return this;
  if (kind == Kind::object && state && state->kind == Kind::dict) return state.get();
  return nullptr;
}

std::string Node::describe() const {
  switch (kind) {
    case Kind::none: return "None";
    case Kind::boolean: return "bool";
    case Kind::integer: return "int";
    case Kind::floating: return "float";
    case Kind::string: return "str";
    case Kind::bytes: return "bytes";
    case Kind::list: return "list";
    case Kind::tuple: return "tuple";
    case Kind::dict: return ordered ? "OrderedDict" : "dict";
    case Kind::tensor: return "tensor";
    case Kind::storage: return "storage";
    case Kind::global: return "global " + module + "." + name;
    case Kind::object: return "object " + module + "." + name;
  }
  return "?";
}

namespace {
Value make(Kind k) {
  auto v = std::make_shared<Node>();
  v->kind = k;
  return v;
}
}  // namespace

Value none() { return make(Kind::none); }
Value boolean(bool b) {
  auto v = make(Kind::boolean);
  v->b = b;
  return v;
}
Value integer(int64_t i) {
  auto v = make(Kind::integer);
  v->i = i;
  return v;
}
Value floating(double f) {
  auto v = make(Kind::floating);
  v->f = f;
  return v;
}
Value string(std::string s) {
  auto v = make(Kind::string);
  v->s = std::move(s);
  return v;
}
Value list(std::vector<Value> items) {
  auto v = make(Kind::list);
  v->items = std::move(items);
  return v;
}
Value tuple(std::vector<Value> items) {
  auto v = make(Kind::tuple);
  v->items = std::move(items);
  return v;
}
Value dict(std::vector<std::pair<Value, Value>> entries, bool ordered) {
  auto v = make(Kind::dict);
  v->entries = std::move(entries);
  v->ordered = ordered;
  return v;
}
Value tensor(torch::Tensor t) {
  auto v = make(Kind::tensor);
  v->tensor = std::move(t);
  return v;
}
Value object(std::string module, std::string name, Value attributes) {
  auto v = make(Kind::object);
  v->module = std::move(module);
  v->name = std::move(name);
  v->newobj = true;
  v->state = std::move(attributes);
  return v;
}

namespace {

const std::pair<const char*, torch::ScalarType> kStorages[] = {
    {"FloatStorage", torch::kFloat32}, {"DoubleStorage", torch::kFloat64}, {"HalfStorage", torch::kFloat16},
    {"BFloat16Storage", torch::kBFloat16}, {"LongStorage", torch::kInt64}, {"IntStorage", torch::kInt32},
    {"ShortStorage", torch::kInt16}, {"CharStorage", torch::kInt8}, {"ByteStorage", torch::kUInt8},
    {"BoolStorage", torch::kBool},
};

}  // namespace

std::string storage_class(torch::ScalarType t) {
  for (auto& [n, d] : kStorages)
    if (d == t) return n;
  throw DataError(std::string("cannot store tensors of dtype ") + c10::toString(t));
}

bool storage_dtype(const std::string& cls, torch::ScalarType* out) {
  for (auto& [n, d] : kStorages)
    if (cls == n) {
      *out = d;
      return true;
    }
  return false;
}

// ---------------------------------------------------------------- reader

namespace {

constexpr size_t kMaxStack = size_t{1} << 20;
constexpr size_t kMaxMemo = size_t{1} << 22;
constexpr int64_t kMaxDims = 64;
// Checkpoints nest a few levels and hold tens of thousands of values; these
// bounds stop a hostile pickle from exhausting the stack (every consumer and
// the destructors walk the tree recursively) or memory (a 1-byte opcode
// makes a node of a few hundred bytes).
constexpr int kMaxDepth = 1000;
constexpr size_t kMaxPushes = size_t{1} << 22;

class Reader {
 public:
  Reader(const std::string& bytes, const StorageLoader& load, const std::string& name)
      : buf_(bytes), load_(load), name_(name) {}

  Value run() {
    while (true) {
      op_pos_ = pos_;
      const uint8_t op = u8();
      if (op == '.') {  // STOP
        if (stack_.size() != 1 || !marks_.empty()) fail("STOP with " + std::to_string(stack_.size()) + " values on the stack");
        return stack_.back();
      }
      if (!(framing_op(op) || scalar_op(op) || container_op(op) || memo_op(op) || object_op(op))) {
        char hex[8];
        std::snprintf(hex, sizeof hex, "0x%02x", op);
        fail(std::string("unsupported opcode ") + hex);
      }
    }
  }

  // Protocol, frames, marks and stack moves; false when `op` is not one of them.
  bool framing_op(uint8_t op) {
    switch (op) {
      case 0x80: u8(); break;                      // PROTO
      case 0x95: take(8); break;                   // FRAME (length is advisory)
      case '(': marks_.push_back(stack_.size()); break;  // MARK
      case '0': pop(); break;                                 // POP
      case '1': pop_mark(); break;                            // POP_MARK
      case '2': push(top()); break;                           // DUP
      default: return false;
    }
    return true;
  }

  // None, booleans, numbers, strings and bytes; false when `op` is not one of them.
  bool scalar_op(uint8_t op) {
    switch (op) {
      case 'N': push(none()); break;
      case 0x88: push(boolean(true)); break;
      case 0x89: push(boolean(false)); break;
      case 'K': push(integer(u8())); break;                   // BININT1
      case 'M': push(integer(le(2))); break;                  // BININT2
      case 'J': push(integer(static_cast<int32_t>(le(4)))); break;  // BININT
      case 0x8a: push(integer(long_bytes(u8()))); break;      // LONG1
      case 0x8b: {                                            // LONG4
        int64_t n = static_cast<int32_t>(le(4));
        if (n < 0) fail("negative LONG4 length");
        push(integer(long_bytes(static_cast<size_t>(n))));
        break;
      }
      case 'I': push(text_int(line())); break;                // INT
      case 'L': {                                             // LONG
        std::string s = line();
        if (!s.empty() && s.back() == 'L') s.pop_back();
        push(text_int(s));
        break;
      }
      case 'G': {                                             // BINFLOAT (big-endian)
        auto p = take(8);
        uint64_t bits = 0;
        for (int k = 0; k < 8; ++k) bits = bits << 8 | static_cast<uint8_t>(p[k]);
        double d;
        std::memcpy(&d, &bits, 8);
        push(floating(d));
        break;
      }
      case 'F': {                                             // FLOAT (text)
        std::string s = line();
        char* end = nullptr;
        double d = std::strtod(s.c_str(), &end);
        if (s.empty() || end != s.c_str() + s.size()) fail("bad FLOAT");
        push(floating(d));
        break;
      }
      case 'X': push(string(chars(le(4)))); break;      // BINUNICODE
      case 0x8c: push(string(chars(u8()))); break;      // SHORT_BINUNICODE
      case 0x8d: push(string(chars(len8()))); break;    // BINUNICODE8
      case 'T': push(bytes_value(chars(le(4)))); break; // BINSTRING
      case 'U': push(bytes_value(chars(u8()))); break;  // SHORT_BINSTRING
      case 'B': push(bytes_value(chars(le(4)))); break; // BINBYTES
      case 'C': push(bytes_value(chars(u8()))); break;  // SHORT_BINBYTES
      case 0x8e: push(bytes_value(chars(len8()))); break;  // BINBYTES8
      default: return false;
    }
    return true;
  }

  // Lists, tuples, dicts, sets and their items; false when `op` is not one of them.
  bool container_op(uint8_t op) {
    switch (op) {
      case ']': push(list()); break;
      case ')': push(tuple()); break;
      case '}': push(dict()); break;
      case 0x8f: push(list()); break;  // EMPTY_SET, read as a list of items
      case 'l': push(holding(list(pop_mark()))); break;
      case 't': push(holding(tuple(pop_mark()))); break;
      case 0x91: push(holding(list(pop_mark()))); break;  // FROZENSET
      case 0x85: push(holding(tuple(popn(1)))); break;
      case 0x86: push(holding(tuple(popn(2)))); break;
      case 0x87: push(holding(tuple(popn(3)))); break;
      case 'd': {
        auto items = pop_mark();
        push(set_items(dict(), items));
        break;
      }
      case 'a': {  // APPEND
        Value v = pop();
        append(top(), {v});
        break;
      }
      case 'e': {  // APPENDS
        auto items = pop_mark();
        append(top(), items);
        break;
      }
      case 0x90: {  // ADDITEMS
        auto items = pop_mark();
        append(top(), items);
        break;
      }
      case 's': {  // SETITEM
        Value v = pop(), k = pop();
        set_items(top(), {k, v});
        break;
      }
      case 'u': {  // SETITEMS
        auto items = pop_mark();
        set_items(top(), items);
        break;
      }
      default: return false;
    }
    return true;
  }

  // The memo: PUT and GET; false when `op` is not one of them.
  bool memo_op(uint8_t op) {
    switch (op) {
      case 'q': memo_put(u8()); break;                 // BINPUT
      case 'r': memo_put(le(4)); break;                // LONG_BINPUT
      case 'p': memo_put(text_index(line())); break;   // PUT
      case 0x94: memo_put(memo_.size()); break;        // MEMOIZE
      case 'h': push(memo_get(u8())); break;           // BINGET
      case 'j': push(memo_get(le(4))); break;          // LONG_BINGET
      case 'g': push(memo_get(text_index(line()))); break;  // GET
      default: return false;
    }
    return true;
  }

  // Globals, reduce, new objects, BUILD and persistent ids; false when `op` is not one of them.
  bool object_op(uint8_t op) {
    switch (op) {
      case 'c': {                                            // GLOBAL
        std::string module = line();
        std::string name = line();
        push(global(module, name));
        break;
      }
      case 0x93: {  // STACK_GLOBAL
        Value name = pop(), module = pop();
        if (!module->is(Kind::string) || !name->is(Kind::string)) fail("STACK_GLOBAL needs two strings");
        push(global(module->s, name->s));
        break;
      }
      case 'R': {  // REDUCE
        Value args = pop(), callable = pop();
        push(reduce(callable, args));
        break;
      }
      case 0x81: {  // NEWOBJ
        Value args = pop(), cls = pop();
        push(new_object(cls, args));
        break;
      }
      case 0x92: {  // NEWOBJ_EX
        pop();  // kwargs
        Value args = pop(), cls = pop();
        push(new_object(cls, args));
        break;
      }
      case 'b': {  // BUILD
        Value state = pop();
        Value obj = top();
        if (obj->is(Kind::object) || obj->is(Kind::dict)) {
          check_unplaced(obj, "BUILD");
          adopt(*obj, state);
          obj->state = state;
        }
        break;
      }
      case 'Q': {  // BINPERSID
        Value pid = pop();
        push(persistent(pid));
        break;
      }
      default: return false;
    }
    return true;
  }

 private:
  [[noreturn]] void fail(const std::string& msg) const {
    throw file_error(name_, "pickle: " + msg + " (byte " + std::to_string(op_pos_) + ")");
  }

  uint8_t u8() {
    if (pos_ >= buf_.size()) fail("truncated");
    return static_cast<uint8_t>(buf_[pos_++]);
  }
  const char* take(uint64_t n) {
    if (n > buf_.size() - pos_) fail("truncated (needs " + std::to_string(n) + " more bytes)");
    const char* p = buf_.data() + pos_;
    pos_ += static_cast<size_t>(n);
    return p;
  }
  std::string chars(uint64_t n) {
    const char* p = take(n);
    return std::string(p, static_cast<size_t>(n));
  }
  uint64_t le(int n) {
    auto p = take(n);
    uint64_t v = 0;
    for (int k = n - 1; k >= 0; --k) v = v << 8 | static_cast<uint8_t>(p[k]);
    return v;
  }
  uint64_t len8() {
    uint64_t n = le(8);
    if (n > buf_.size()) fail("length beyond the end of the pickle");
    return n;
  }
  int64_t long_bytes(size_t n) {
    if (n > 8) fail("integer wider than 64 bits");
    auto p = reinterpret_cast<const uint8_t*>(take(n));
    if (n == 0) return 0;
    uint64_t v = 0;
    for (size_t k = n; k-- > 0;) v = v << 8 | p[k];
    if (n < 8 && (p[n - 1] & 0x80)) v |= ~uint64_t{0} << (8 * n);  // sign-extend
    return static_cast<int64_t>(v);
  }
  std::string line() {
    size_t end = buf_.find('\n', pos_);
    if (end == std::string::npos) fail("truncated text argument");
    std::string s = buf_.substr(pos_, end - pos_);
    pos_ = end + 1;
    return s;
  }
  Value text_int(const std::string& s) {
    if (s == "00") return boolean(false);
    if (s == "01") return boolean(true);
    try {
      size_t used = 0;
      long long v = std::stoll(s, &used);
      if (used != s.size()) fail("bad INT");
      return integer(v);
    } catch (const std::logic_error&) {
      fail("bad or oversized INT '" + s.substr(0, 30) + "'");
    }
  }
  size_t text_index(const std::string& s) {
    Value v = text_int(s);
    if (!v->is(Kind::integer) || v->i < 0) fail("bad memo index");
    return static_cast<size_t>(v->i);
  }
  Value bytes_value(std::string s) {
    auto v = make(Kind::bytes);
    v->s = std::move(s);
    return v;
  }

  void push(Value v) {
    if (stack_.size() >= kMaxStack) fail("stack too deep");
    if (++pushes_ > kMaxPushes) fail("more than " + std::to_string(kMaxPushes) + " values");
    stack_.push_back(std::move(v));
  }
  // `child` goes inside `parent`. Values are never changed once inside
  // another, and none inside itself, so the tree has no cycles and `depth`
  // stays exact.
  void adopt(Node& parent, const Value& child) {
    if (child.get() == &parent) fail("a " + parent.describe() + " inside itself");
    child->placed = true;
    parent.depth = std::max(parent.depth, child->depth + 1);
    if (parent.depth > kMaxDepth) fail("values nested deeper than " + std::to_string(kMaxDepth) + " levels");
  }
  Value holding(Value c) {
    for (const Value& v : c->items) adopt(*c, v);
    return c;
  }
  void check_unplaced(const Value& target, const char* op) {
    if (target->placed) fail(std::string(op) + " on a " + target->describe() + " already inside another value");
  }
  Value pop() {
    if (stack_.empty() || (!marks_.empty() && stack_.size() <= marks_.back())) fail("stack underflow");
    Value v = stack_.back();
    stack_.pop_back();
    return v;
  }
  Value top() {
    if (stack_.empty() || (!marks_.empty() && stack_.size() <= marks_.back())) fail("stack underflow");
    return stack_.back();
  }
  std::vector<Value> popn(size_t n) {
    std::vector<Value> out(n);
    for (size_t k = n; k-- > 0;) out[k] = pop();
    return out;
  }
  std::vector<Value> pop_mark() {
    if (marks_.empty()) fail("no MARK on the stack");
    size_t m = marks_.back();
    marks_.pop_back();
    std::vector<Value> out(stack_.begin() + static_cast<std::ptrdiff_t>(m), stack_.end());
    stack_.resize(m);
    return out;
  }
  void memo_put(size_t index) {
    if (index >= kMaxMemo) fail("memo index too large");
    memo_[index] = top();
  }
  Value memo_get(size_t index) {
    auto it = memo_.find(index);
    if (it == memo_.end()) fail("memo key " + std::to_string(index) + " not defined");
    return it->second;
  }

  void append(const Value& target, const std::vector<Value>& items) {
    if (!target->is(Kind::list)) fail("APPEND to a " + target->describe());
    check_unplaced(target, "APPEND");
    for (const Value& v : items) adopt(*target, v);
    target->items.insert(target->items.end(), items.begin(), items.end());
  }
  Value set_items(const Value& target, const std::vector<Value>& items) {
    if (!target->is(Kind::dict)) fail("SETITEM on a " + target->describe());
    if (items.size() % 2) fail("odd number of items for SETITEMS");
    check_unplaced(target, "SETITEM");
    for (const Value& v : items) adopt(*target, v);
    for (size_t k = 0; k < items.size(); k += 2) {
      // A later value replaces an earlier one with an equal simple key.
      bool replaced = false;
      const Value& key = items[k];
      if (key->is(Kind::string) || key->is(Kind::integer))
        for (auto& e : target->entries)
          if (e.first->kind == key->kind && e.first->s == key->s && e.first->i == key->i) {
            e.second = items[k + 1];
            replaced = true;
            break;
          }
      if (!replaced) target->entries.emplace_back(key, items[k + 1]);
    }
    return target;
  }

  Value global(const std::string& module, const std::string& name) {
    auto v = make(Kind::global);
    v->module = module;
    v->name = name;
    return v;
  }
  bool is_global(const Value& v, const char* module, const char* name) const {
    return v->is(Kind::global) && v->module == module && v->name == name;
  }

  Value new_object(const Value& cls, const Value& args) {
    auto v = make(Kind::object);
    if (cls->is(Kind::global)) {
      v->module = cls->module;
      v->name = cls->name;
    } else {
      v->name = "<" + cls->describe() + ">";
    }
    if (args->is(Kind::tuple)) v->items = args->items;
    holding(v);
    v->newobj = true;
    return v;
  }

  Value reduce(const Value& callable, const Value& args) {
    if (!args->is(Kind::tuple)) fail("REDUCE arguments must be a tuple");
    if (is_global(callable, "collections", "OrderedDict")) {
      Value d = dict({}, true);
      if (args->items.size() == 1 && args->items[0]->is(Kind::list)) {
        for (auto& pair : args->items[0]->items) {
          if (!(pair->is(Kind::tuple) || pair->is(Kind::list)) || pair->items.size() != 2)
            fail("OrderedDict items must be pairs");
          set_items(d, pair->items);
        }
      } else if (!args->items.empty()) {
        fail("unexpected OrderedDict arguments");
      }
      return d;
    }
    if (is_global(callable, "torch._utils", "_rebuild_tensor_v2")) return rebuild_tensor(args->items);
    if (is_global(callable, "torch._utils", "_rebuild_parameter") ||
        is_global(callable, "torch._utils", "_rebuild_parameter_with_state")) {
      if (args->items.empty() || !args->items[0]->is(Kind::tensor)) fail("_rebuild_parameter without a tensor");
      return tensor(args->items[0]->tensor);
    }
    // Anything else stays an inert record of the call that was asked for.
    Value v = new_object(callable, args);
    v->newobj = false;
    return v;
  }

  std::vector<int64_t> int_tuple(const Value& v, const char* what) {
    if (!v->is(Kind::tuple) && !v->is(Kind::list)) fail(std::string("tensor ") + what + " must be a tuple");
    if (static_cast<int64_t>(v->items.size()) > kMaxDims) fail(std::string("tensor ") + what + " has too many dims");
    std::vector<int64_t> out;
    for (auto& e : v->items) {
      if (!e->is(Kind::integer) || e->i < 0) fail(std::string("tensor ") + what + " must hold non-negative ints");
      out.push_back(e->i);
    }
    return out;
  }

  Value rebuild_tensor(const std::vector<Value>& a) {
    if (a.size() < 4) fail("_rebuild_tensor_v2 needs (storage, offset, size, stride, ...)");
    if (!a[0]->is(Kind::storage)) fail("_rebuild_tensor_v2 without a storage");
    if (!a[1]->is(Kind::integer) || a[1]->i < 0) fail("bad tensor storage offset");
    auto size = int_tuple(a[2], "size");
    auto stride = int_tuple(a[3], "stride");
    if (size.size() != stride.size()) fail("tensor size and stride differ in length");
    const torch::Tensor& storage = a[0]->tensor;
    int64_t offset = a[1]->i, numel = storage.numel();
    // The last element addressed must lie inside the storage (with overflow guards).
    bool empty = false;
    int64_t extent = offset;
    for (size_t d = 0; d < size.size(); ++d) {
      if (size[d] == 0) empty = true;
      if (size[d] > (int64_t{1} << 40) || stride[d] > (int64_t{1} << 40)) fail("tensor dimension too large");
      extent += (size[d] - 1) * stride[d];
      if (extent > (int64_t{1} << 50)) fail("tensor extent too large");
    }
    if (!empty && (offset >= numel || extent >= numel))
      fail("tensor reaches past its storage '" + a[0]->storage_key + "' (" + std::to_string(numel) + " elements)");
    if (empty && offset > numel) fail("tensor offset past its storage");
    return tensor(empty ? torch::empty(size, storage.options()) : storage.as_strided(size, stride, offset));
  }

  Value persistent(const Value& pid) {
    if (!pid->is(Kind::tuple) || pid->items.size() != 5 || !pid->items[0]->is(Kind::string) ||
        pid->items[0]->s != "storage")
      fail("persistent id is not a ('storage', type, key, location, numel) tuple");
    const Value& type = pid->items[1];
    const Value& key = pid->items[2];
    const Value& numel = pid->items[4];
    torch::ScalarType dtype;
    if (!type->is(Kind::global) || type->module != "torch" || !storage_dtype(type->name, &dtype))
      fail("unknown storage type " + type->describe());
    if (!key->is(Kind::string) || !numel->is(Kind::integer) || numel->i < 0) fail("bad storage key or size");
    auto it = storages_.find(key->s);
    if (it == storages_.end()) {
      torch::Tensor t = load_(key->s, dtype, numel->i);
      if (!t.defined() || t.dim() != 1 || t.numel() != numel->i || t.scalar_type() != dtype)
        fail("storage '" + key->s + "' could not be loaded");
      it = storages_.emplace(key->s, t).first;
    } else if (it->second.scalar_type() != dtype || it->second.numel() != numel->i) {
      fail("storage '" + key->s + "' referenced with two different types or sizes");
    }
    auto v = make(Kind::storage);
    v->tensor = it->second;
    v->storage_key = key->s;
    return v;
  }

  const std::string& buf_;
  const StorageLoader& load_;
  const std::string& name_;
  size_t pos_ = 0, op_pos_ = 0, pushes_ = 0;
  std::vector<Value> stack_;
  std::vector<size_t> marks_;
  std::unordered_map<size_t, Value> memo_;
  std::map<std::string, torch::Tensor> storages_;
};

}  // namespace

Value parse(const std::string& bytes, const StorageLoader& load, const std::string& name) {
  return Reader(bytes, load, name).run();
}

// ---------------------------------------------------------------- writer

namespace {

class Writer {
 public:
  explicit Writer(std::vector<std::pair<std::string, torch::Tensor>>& storages) : storages_(storages) {}

  std::string run(const Value& root) {
    out_ += "\x80\x02";
    value(root, 0);
    out_ += '.';
    return out_;
  }

 private:
  void op(char c) { out_ += c; }
  void u32(uint32_t v) {
    for (int k = 0; k < 4; ++k) out_ += static_cast<char>(v >> (8 * k) & 0xff);
  }
  void str(const std::string& s) {
    op('X');
    u32(static_cast<uint32_t>(s.size()));
    out_ += s;
  }
  void global(const std::string& module, const std::string& name) { out_ += "c" + module + "\n" + name + "\n"; }
  void int_value(int64_t i) {
    if (i >= 0 && i < 256) {
      op('K');
      out_ += static_cast<char>(i);
    } else if (i >= 0 && i < 65536) {
      op('M');
      out_ += static_cast<char>(i & 0xff);
      out_ += static_cast<char>(i >> 8);
    } else if (i >= INT32_MIN && i <= INT32_MAX) {
      op('J');
      u32(static_cast<uint32_t>(static_cast<int32_t>(i)));
    } else {
      op('\x8a');
      out_ += '\x08';
      auto u = static_cast<uint64_t>(i);
      for (int k = 0; k < 8; ++k) out_ += static_cast<char>(u >> (8 * k) & 0xff);
    }
  }
  void int_tuple(c10::IntArrayRef v) {
    op('(');
    for (auto x : v) int_value(x);
    op('t');
  }

  void value(const Value& v, int depth) {
    if (!v) throw DataError("pickle writer: null value");
    if (depth > 1000) throw DataError("pickle writer: value nested too deeply (a cycle?)");
    switch (v->kind) {
      case Kind::none: op('N'); break;
      case Kind::boolean: op(v->b ? '\x88' : '\x89'); break;
      case Kind::integer: int_value(v->i); break;
      case Kind::floating: {
        op('G');
        uint64_t bits;
        std::memcpy(&bits, &v->f, 8);
        for (int k = 7; k >= 0; --k) out_ += static_cast<char>(bits >> (8 * k) & 0xff);
        break;
      }
      case Kind::string: str(v->s); break;
      case Kind::bytes:
        op('B');  // BINBYTES (protocol 3 opcode; Python reads it under any protocol)
        u32(static_cast<uint32_t>(v->s.size()));
        out_ += v->s;
        break;
      case Kind::list:
        op(']');
        if (!v->items.empty()) {
          op('(');
          for (auto& e : v->items) value(e, depth + 1);
          op('e');
        }
        break;
      case Kind::tuple:
        op('(');
        for (auto& e : v->items) value(e, depth + 1);
        op('t');
        break;
      case Kind::dict:
        if (v->ordered) {
          global("collections", "OrderedDict");
          op(')');
          op('R');
        } else {
          op('}');
        }
        if (!v->entries.empty()) {
          op('(');
          for (auto& [k, e] : v->entries) {
            value(k, depth + 1);
            value(e, depth + 1);
          }
          op('u');
        }
        if (v->ordered && v->state) {  // e.g. a state dict's _metadata attribute
          value(v->state, depth + 1);
          op('b');
        }
        break;
      case Kind::tensor: tensor_value(v->tensor); break;
      case Kind::global: global(v->module, v->name); break;
      case Kind::object:
        global(v->module, v->name);
        op('(');
        for (auto& e : v->items) value(e, depth + 1);
        op('t');
        op(v->newobj ? '\x81' : 'R');
        if (v->state) {
          value(v->state, depth + 1);
          op('b');
        }
        break;
      case Kind::storage: throw DataError("pickle writer: bare storages are not supported; write tensors");
    }
  }

  void tensor_value(const torch::Tensor& t_in) {
    torch::Tensor t = t_in.detach().to(torch::kCPU).contiguous();
    std::string key = std::to_string(storages_.size());
    storages_.emplace_back(key, t);
    global("torch._utils", "_rebuild_tensor_v2");
    op('(');
    op('(');
    str("storage");
    global("torch", storage_class(t.scalar_type()));
    str(key);
    str("cpu");
    int_value(t.numel());
    op('t');
    op('Q');
    int_value(0);
    int_tuple(t.sizes());
    int_tuple(t.strides());
    op('\x89');
    global("collections", "OrderedDict");
    op(')');
    op('R');
    op('t');
    op('R');
  }

  std::vector<std::pair<std::string, torch::Tensor>>& storages_;
  std::string out_;
};

}  // namespace

std::string write(const Value& root, std::vector<std::pair<std::string, torch::Tensor>>& storages) {
  return Writer(storages).run(root);
}

// ---------------------------------------------------------------- JSON

Value from_json(const nlohmann::json& j) {
  if (j.is_null()) return none();
  if (j.is_boolean()) return boolean(j.get<bool>());
  if (j.is_number_integer()) return integer(j.get<int64_t>());
  if (j.is_number()) return floating(j.get<double>());
  if (j.is_string()) return string(j.get<std::string>());
  if (j.is_array()) {
    std::vector<Value> items;
    for (auto& e : j) items.push_back(from_json(e));
    return list(std::move(items));
  }
  std::vector<std::pair<Value, Value>> entries;
  for (auto& [k, e] : j.items()) entries.emplace_back(string(k), from_json(e));
  return dict(std::move(entries));
}

namespace {
nlohmann::json to_json_at(const Value& v, int depth) {
  if (!v || depth > 200) throw DataError("value nested too deeply");
  switch (v->kind) {
    case Kind::none: return nullptr;
    case Kind::boolean: return v->b;
    case Kind::integer: return v->i;
    case Kind::floating: return v->f;
    case Kind::string: return v->s;
    case Kind::list:
    case Kind::tuple: {
      auto a = nlohmann::json::array();
      for (auto& e : v->items) a.push_back(to_json_at(e, depth + 1));
      return a;
    }
    case Kind::dict:
    case Kind::object: {
      const Node* attrs = v->attributes();
      if (!attrs) throw DataError("cannot represent " + v->describe() + " as JSON");
      auto o = nlohmann::json::object();
      for (auto& [k, e] : attrs->entries) {
        std::string key = k->is(Kind::string) ? k->s : k->is(Kind::integer) ? std::to_string(k->i) : "";
        if (key.empty() && !k->is(Kind::string)) throw DataError("cannot represent a " + k->describe() + " key as JSON");
        o[key] = to_json_at(e, depth + 1);
      }
      return o;
    }
    default: throw DataError("cannot represent " + v->describe() + " as JSON");
  }
}
}  // namespace

nlohmann::json to_json(const Value& v) { return to_json_at(v, 0); }

}  // namespace tulip::pickle
