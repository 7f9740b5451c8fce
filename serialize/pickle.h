// A data-only reader and writer for the pickle subset torch.save uses
// (protocol 2, plus the few protocol 3-4 opcodes newer writers emit).
// Reading never imports or calls anything: GLOBAL names become inert
// records, and only three calls are understood, as data constructors:
// collections.OrderedDict, torch._utils._rebuild_tensor_v2 and
// torch._utils._rebuild_parameter. Anything else (os.system, builtins.eval,
// argparse.Namespace, ...) is kept as an inert `object` record.
#pragma once
#include <torch/torch.h>

#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

namespace tulip::pickle {

struct Node;
using Value = std::shared_ptr<Node>;

enum class Kind { none, boolean, integer, floating, string, bytes, list, tuple, dict, tensor, storage, global, object };

struct Node {
  Kind kind = Kind::none;
  bool b = false;
  int64_t i = 0;
  double f = 0;
  std::string s;                               // string, bytes
  std::string module, name;                    // global; object: its class or callable
  std::vector<Value> items;                    // list, tuple; object: constructor arguments
  std::vector<std::pair<Value, Value>> entries;  // dict, in insertion order
  bool ordered = false;                        // dict: a collections.OrderedDict
  bool newobj = false;                         // object: made by NEWOBJ (cls.__new__) rather than a call
  Value state;                                 // object/dict: what BUILD set (Namespace attributes)
  torch::Tensor tensor;                        // tensor; storage: 1-D, all elements
  std::string storage_key;                     // storage: archive record data/<key>
  int depth = 0;                               // reader: levels of containers below this one
  bool placed = false;                         // reader: already inside another value

  bool is(Kind k) const { return kind == k; }
  // dict lookup by string key; nullptr when absent or not a dict.
  Value get(const std::string& key) const;
  // Attributes of an object made by NEWOBJ+BUILD (argparse.Namespace) or a dict.
  const Node* attributes() const;
  std::string describe() const;  // short type name for messages
};

Value none();
Value boolean(bool b);
Value integer(int64_t i);
Value floating(double f);
Value string(std::string s);
Value list(std::vector<Value> items = {});
Value tuple(std::vector<Value> items = {});
Value dict(std::vector<std::pair<Value, Value>> entries = {}, bool ordered = false);
Value tensor(torch::Tensor t);
// An instance built like pickle builds plain classes: cls.__new__(cls) then
// __dict__.update(attributes), e.g. object("argparse", "Namespace", dict{...}).
Value object(std::string module, std::string name, Value attributes);

// Returns all elements of storage `key` as a 1-D tensor of `dtype` with `numel` elements.
using StorageLoader = std::function<torch::Tensor(const std::string& key, torch::ScalarType dtype, int64_t numel)>;

// Parses a whole pickle. DataError "<name>: pickle: <problem> (byte N)" on
// anything malformed, truncated or outside the subset; never executes code.
Value parse(const std::string& bytes, const StorageLoader& load, const std::string& name);

// Protocol-2 pickle of a value tree; tensors become storage references with
// keys "0", "1", ... appended (contiguous, CPU) to `storages`.
std::string write(const Value& root, std::vector<std::pair<std::string, torch::Tensor>>& storages);

// torch's storage class name for a dtype ("FloatStorage") and back.
std::string storage_class(torch::ScalarType t);
bool storage_dtype(const std::string& cls, torch::ScalarType* out);

// JSON <-> value tree (objects become dicts, tensors are not representable).
Value from_json(const nlohmann::json& j);
nlohmann::json to_json(const Value& v);  // throws DataError for tensors/objects without attributes

}  // namespace tulip::pickle
