#include "train/state.h"

#include <filesystem>

#include "model/checkpoint.h"
#include "util/error.h"

namespace fs = std::filesystem;

namespace tulip {

namespace P = pickle;

bool LossScaler::update(bool found_inf) {
  if (!enabled) return true;
  if (found_inf) {
    scale *= backoff_factor;
    growth_tracker = 0;
    return false;
  }
  if (++growth_tracker >= growth_interval) {
    scale *= growth_factor;
    growth_tracker = 0;
  }
  return true;
}

namespace {

using Entries = std::vector<std::pair<P::Value, P::Value>>;

using KV = std::vector<std::pair<std::string, P::Value>>;

P::Value kv_dict(const KV& kv) {
  Entries e;
  for (auto& [k, v] : kv) e.emplace_back(P::string(k), v);
  return P::dict(std::move(e));
}

// PyTorch's optimizer.state_dict(): params numbered across groups in order.
P::Value optimizer_value(torch::optim::AdamW& optim) {
  Entries state;
  std::vector<P::Value> groups;
  int64_t index = 0;
  for (auto& g : optim.param_groups()) {
    auto& o = static_cast<torch::optim::AdamWOptions&>(g.options());
    std::vector<P::Value> ids;
    for (auto& p : g.params()) {
      ids.push_back(P::integer(index));
      auto it = optim.state().find(c10::guts::to_string(p.unsafeGetTensorImpl()));
      if (it != optim.state().end()) {
        auto& s = static_cast<torch::optim::AdamWParamState&>(*it->second);
        state.emplace_back(P::integer(index),
                           kv_dict(KV{{"step", P::tensor(torch::tensor(double(s.step()), torch::kFloat32))},
                                    {"exp_avg", P::tensor(s.exp_avg().detach().cpu())},
                                    {"exp_avg_sq", P::tensor(s.exp_avg_sq().detach().cpu())}}));
      }
      ++index;
    }
    groups.push_back(kv_dict(KV{{"lr", P::floating(o.lr())},
                              {"betas", P::tuple({P::floating(std::get<0>(o.betas())),
                                                  P::floating(std::get<1>(o.betas()))})},
                              {"eps", P::floating(o.eps())},
                              {"weight_decay", P::floating(o.weight_decay())},
                              {"amsgrad", P::boolean(o.amsgrad())},
                              {"foreach", P::none()},
                              {"maximize", P::boolean(false)},
                              {"capturable", P::boolean(false)},
                              {"params", P::list(ids)}}));
  }
  return kv_dict(KV{{"state", P::dict(std::move(state))}, {"param_groups", P::list(groups)}});
}

void restore_optimizer(torch::optim::AdamW& optim, const P::Value& v, const std::string& src) {
  if (!v || !v->is(P::Kind::dict)) throw file_error(src, "checkpoint has no optimizer state to resume from");
  auto state = v->get("state");
  auto groups = v->get("param_groups");
  if (!state || !groups || !groups->is(P::Kind::list) || groups->items.size() != optim.param_groups().size())
    throw file_error(src, "optimizer state does not match this model's parameter groups");
  std::vector<torch::Tensor> params;
  for (size_t gi = 0; gi < optim.param_groups().size(); ++gi) {
    auto& g = optim.param_groups()[gi];
    auto ids = groups->items[gi]->get("params");
    if (!ids || ids->items.size() != g.params().size())
      throw file_error(src, "optimizer group " + std::to_string(gi) + " has a different number of parameters");
    if (auto lr = groups->items[gi]->get("lr"))
      static_cast<torch::optim::AdamWOptions&>(g.options()).lr(lr->is(P::Kind::floating) ? lr->f : double(lr->i));
    for (auto& p : g.params()) params.push_back(p);
  }
  for (auto& [k, s] : state->entries) {
    if (!k->is(P::Kind::integer) || k->i < 0 || size_t(k->i) >= params.size())
      throw file_error(src, "optimizer state names parameter " + k->describe() + " that does not exist");
    const torch::Tensor& p = params[size_t(k->i)];
    auto avg = s->get("exp_avg"), sq = s->get("exp_avg_sq"), step = s->get("step");
    if (!avg || !sq || !step || !avg->is(P::Kind::tensor) || !sq->is(P::Kind::tensor) ||
        avg->tensor.sizes() != p.sizes() || sq->tensor.sizes() != p.sizes())
      throw file_error(src, "optimizer state of parameter " + std::to_string(k->i) + " is malformed");
    auto ps = std::make_unique<torch::optim::AdamWParamState>();
    ps->step(step->is(P::Kind::tensor) ? int64_t(step->tensor.item<double>()) : step->i);
    ps->exp_avg(avg->tensor.to(p.device()).clone());
    ps->exp_avg_sq(sq->tensor.to(p.device()).clone());
    optim.state()[c10::guts::to_string(p.unsafeGetTensorImpl())] = std::move(ps);
  }
}

// The model part of args as the reference's argparse holds it (its tools read
// TULIP runs); other kinds name themselves and their sizes.
std::vector<std::pair<std::string, P::Value>> model_args(const TrainOptions& opt) {
  const Size2 low = opt.model.low(), high = opt.model.high();
  std::vector<std::pair<std::string, P::Value>> a = {
      {"model_select", P::string(opt.model.kind == ModelKind::tulip ? opt.model_name : opt.model.name())},
      {"img_size_low_res", P::list({P::integer(low[0]), P::integer(low[1])})},
      {"img_size_high_res", P::list({P::integer(high[0]), P::integer(high[1])})},
  };
  if (opt.model.kind != ModelKind::tulip) return a;
  const ModelConfig& m = opt.model.tulip;
  const std::vector<std::pair<std::string, P::Value>> t = {
      {"window_size", P::list({P::integer(m.window_size[0]), P::integer(m.window_size[1])})},
      {"patch_size", P::list({P::integer(m.patch_size[0]), P::integer(m.patch_size[1])})},
      {"in_chans", P::integer(m.in_chans)},
      {"pixel_shuffle", P::boolean(m.pixel_shuffle)},
      {"circular_padding", P::boolean(m.circular_padding)},
      {"log_transform", P::boolean(m.log_transform)},
      {"patch_unmerging", P::boolean(m.patch_unmerging)},
  };
  a.insert(a.end(), t.begin(), t.end());
  return a;
}

double number(const P::Value& v, double fallback) {
  if (!v) return fallback;
  if (v->is(P::Kind::floating)) return v->f;
  if (v->is(P::Kind::integer)) return double(v->i);
  return fallback;
}

}  // namespace

void save_train_checkpoint(const std::string& path, Network& net, torch::optim::AdamW& optim,
                           const TrainState& st, const TrainOptions& opt) {
  // args: what the reference's argparse would hold, so its tools read the run.
  std::vector<std::pair<std::string, P::Value>> args = model_args(opt);
  const std::vector<std::pair<std::string, P::Value>> run = {
      {"dataset_select", P::string(opt.profile.name)},
      {"data_path_low_res", P::string(opt.low_data)},
      {"data_path_high_res", P::string(opt.data)},
      {"batch_size", P::integer(opt.batch)},
      {"epochs", P::integer(opt.epochs)},
      {"accum_iter", P::integer(opt.accum_iter)},
      {"lr", P::floating(opt.lr)},
      {"min_lr", P::floating(opt.min_lr)},
      {"warmup_epochs", P::floating(opt.warmup_epochs)},
      {"weight_decay", P::floating(opt.weight_decay)},
      {"seed", P::integer(int64_t(opt.seed))},
      {"crop", P::boolean(opt.crop_width > 0)},
      {"roll", P::boolean(opt.roll)},
  };
  args.insert(args.end(), run.begin(), run.end());
  Entries arg_entries;
  for (auto& [k, v] : args) arg_entries.emplace_back(P::string(k), v);
  P::Value ns = P::object("argparse", "Namespace", P::dict(std::move(arg_entries)));

  P::Value scaler = st.scaler.enabled
                        ? kv_dict(KV{{"scale", P::floating(st.scaler.scale)},
                                   {"growth_factor", P::floating(st.scaler.growth_factor)},
                                   {"backoff_factor", P::floating(st.scaler.backoff_factor)},
                                   {"growth_interval", P::integer(st.scaler.growth_interval)},
                                   {"_growth_tracker", P::integer(st.scaler.growth_tracker)}})
                        : kv_dict(KV{});
  std::vector<std::pair<std::string, P::Value>> resume = {
      {"epoch", P::integer(st.epoch)},
      {"step_in_epoch", P::integer(st.step_in_epoch)},
      {"global_step", P::integer(st.global_step)},
      {"best_val_mae_m", P::floating(st.best_val_mae_m)},
      {"epoch_loss_sum", P::floating(st.epoch_loss_sum)},
      {"epoch_loss_count", P::integer(st.epoch_loss_count)},
      {"first_loss", P::floating(st.first_loss)},
      {"train_seconds", P::floating(st.train_seconds)},
      {"finished", P::boolean(st.finished)},
  };
  if (st.rng_state.defined()) resume.emplace_back("rng_state", P::tensor(st.rng_state));
  // 'epoch' as the reference: the last finished epoch.
  save_checkpoint(path, *net,
                  {{"optimizer", optimizer_value(optim)},
                   {"epoch", P::integer(st.step_in_epoch == 0 ? st.epoch - 1 : st.epoch)},
                   {"scaler", scaler},
                   {"args", ns},
                   {"tulip_train", kv_dict(resume)}});
}

void load_train_checkpoint(const std::string& path, Network& net, torch::optim::AdamW& optim, TrainState& st) {
  Checkpoint ck = read_checkpoint(path);
  load_state_dict(*net, ck.model, path);
  restore_optimizer(optim, ck.get("optimizer"), path);
  auto tr = ck.get("tulip_train");
  if (tr) {
    st.epoch = int(number(tr->get("epoch"), 0));
    st.step_in_epoch = int64_t(number(tr->get("step_in_epoch"), 0));
    st.global_step = int64_t(number(tr->get("global_step"), 0));
    st.best_val_mae_m = number(tr->get("best_val_mae_m"), -1);
    st.epoch_loss_sum = number(tr->get("epoch_loss_sum"), 0);
    st.epoch_loss_count = int64_t(number(tr->get("epoch_loss_count"), 0));
    st.first_loss = number(tr->get("first_loss"), -1);
    st.train_seconds = number(tr->get("train_seconds"), 0);
    if (auto f = tr->get("finished"); f && f->is(P::Kind::boolean)) st.finished = f->b;
    if (auto r = tr->get("rng_state"); r && r->is(P::Kind::tensor)) st.rng_state = r->tensor.clone();
  } else {
    // A reference checkpoint: 'epoch' is the last finished one.
    st.epoch = int(number(ck.get("epoch"), -1)) + 1;
  }
  if (auto sc = ck.get("scaler"); sc && sc->get("scale")) {
    st.scaler.scale = number(sc->get("scale"), st.scaler.scale);
    st.scaler.growth_tracker = int64_t(number(sc->get("_growth_tracker"), 0));
  }
}

std::string resume_path(const std::string& arg) {
  if (fs::is_directory(arg)) {
    auto p = fs::path(arg) / "last.pth";
    if (!fs::exists(p)) throw file_error(arg, "no last.pth to resume from in this run folder");
    return p.string();
  }
  if (!fs::exists(arg)) throw file_error(arg, "checkpoint to resume from does not exist");
  return arg;
}

}  // namespace tulip
