#include "propeml/models/models.h"

#include "propeml/common/param_table.h"
#include "propeml/io/io.h"
#include "propeml/models/mlp.h"

#include <ceres/ceres.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <iomanip>
#include <iterator>
#include <random>
#include <sstream>

namespace propeml {

template <>
const ParamTable<MlpParams>& paramTable<MlpParams>() {
  using P = MlpParams;
  using R = ParamRange;
  static const ParamTable<P> t = {
      {"hidden", &P::hidden, R::closed(1, 1024), "", "Units per hidden layer (must match saved models)", ""},
      {"layers", &P::layers, R::closed(1, 8), "", "Hidden layers (must match saved models)", ""},
      {"learning_rate", &P::learning_rate, R::leftOpen(0.0, 1.0), "", "Adam step size", ""},
      {"beta1", &P::beta1, R::rightOpen(0.0, 1.0), "", "Adam", ""},
      {"beta2", &P::beta2, R::rightOpen(0.0, 1.0), "", "Adam", ""},
      {"epsilon", &P::epsilon, R::open(0.0, 1.0), "", "Adam", ""},
      {"batch_size", &P::batch_size, R::closed(1, 1e6), "", "Examples per Adam step", ""},
      {"max_epochs", &P::max_epochs, R::closed(1, 1e5), "", "Offline training only", ""},
      {"validation_fraction", &P::validation_fraction, R::closed(0.0, 0.9), "",
       "Offline early stopping: share held out", ""},
      {"patience", &P::patience, R::closed(1, 1e5), "", "Epochs without validation gain before stopping", ""},
      {"seed", &P::seed, R::atLeast(0), "", "Weights, shuffling, validation split", ""},
      {"online_holdout_fraction", &P::online_holdout_fraction, R::closed(0.0, 0.9), "",
       "Online update: newest share of the recent samples held back to judge it; 0: no check, always applied", ""},
      {"online_min_gain_db", &P::online_min_gain_db, R::closed(0.0, 100.0), "dB",
       "Online update: applied only if it lowers the held-back MAE by more than this", ""},
      {"online_rehearsal", &P::online_rehearsal, R::closed(0.0, 100.0), "",
       "Online update: older samples of the mission trained on per recent sample (keeps what was learned)", ""},
  };
  return t;
}

void MlpParams::validate(const std::string& prefix) const { checkRanges(*this, prefix); }

const std::vector<std::string>& modelNames() {
  static const std::vector<std::string> names = {
      "simple_path_loss", "visibility", "shadowing_heuristic", "two_ray", "knife_edge", "reflection_diffraction",
      "nn_vis",           "nn_vox",     "nn_ref",              "nn_diff", "nn_all"};
  return names;
}

namespace {

/// The model file: "propeml-model/2", "model NAME", the ResidualScale line,
/// then the model's own part. propeml-model/1 (before the predictive
/// distribution) had no ResidualScale line.
constexpr const char* kMagic = "propeml-model/2";
constexpr const char* kMagicV1 = "propeml-model/1";

void writeHeader(std::ostream& out, const std::string& name, const ResidualScale& u) {
  out << kMagic << "\nmodel " << name << "\n";
  u.write(out);
}

// ---------------------------------------------------------------------------
// Conventional models: PL = theta . phi(f) + offset(f), fitted by Ceres.

constexpr int kMaxTerms = 3;

/// Residual theta . phi + offset - PL of one example (N parameters).
template <int N>
struct LinearResidual {
  double phi[N];
  double offset;
  double target;
  template <typename T>
  bool operator()(const T* const theta, T* residual) const {
    T r = T(offset - target);
    for (int i = 0; i < N; ++i) r += theta[i] * T(phi[i]);
    residual[0] = r;
    return true;
  }
};

/// One least-squares line (or plane) over a subset of the examples.
struct LinearFit {
  std::vector<std::string> names;  // parameter names
  std::vector<double> theta;
  std::vector<double> lower;  // lower bounds (-inf: none)
  std::size_t n = 0;          // examples used
};

using PhiFn = std::function<void(const LinkFeatureSet&, double* phi)>;
using OffsetFn = std::function<double(const LinkFeatureSet&)>;

/// 10 log10(d / 1 m): the log-distance regressor (eta is per decade / 10).
double tenLogD(const LinkFeatureSet& f) { return 10.0 * f.log10_distance; }

Expected<void> solve(LinearFit& fit, const std::vector<const Example*>& ex, const PhiFn& phi, const OffsetFn& off) {
  const int N = int(fit.theta.size());
  fit.n = ex.size();
  if (ex.size() < std::size_t(N)) {
    return Expected<void>::failure("needs at least " + std::to_string(N) + " examples, got " +
                                   std::to_string(ex.size()));
  }
  // The functors and cost functions of every example in two arrays (the
  // problem owns neither): two allocations instead of three per example and
  // no ownership bookkeeping. The same cost functions in the same order, so
  // the same solve as with one `new` each.
  using Cost2 = ceres::AutoDiffCostFunction<LinearResidual<2>, 1, 2>;
  using Cost3 = ceres::AutoDiffCostFunction<LinearResidual<3>, 1, 3>;
  std::vector<LinearResidual<2>> f2;
  std::vector<LinearResidual<3>> f3;
  std::vector<Cost2> c2;
  std::vector<Cost3> c3;
  if (N == 2) {
    f2.reserve(ex.size());
    c2.reserve(ex.size());
  } else {
    f3.reserve(ex.size());
    c3.reserve(ex.size());
  }
  ceres::Problem::Options problem_options;
  problem_options.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.disable_all_safety_checks = true;  // one parameter block, added once
  ceres::Problem problem(problem_options);  // after the arrays: destroyed before them
  double* theta = fit.theta.data();
  for (const Example* e : ex) {
    double p[kMaxTerms] = {0, 0, 0};
    phi(e->features, p);
    const double o = off(e->features);
    ceres::CostFunction* cost = nullptr;
    if (N == 2) {
      f2.push_back(LinearResidual<2>{{p[0], p[1]}, o, e->path_loss_db});
      cost = &c2.emplace_back(&f2.back(), ceres::DO_NOT_TAKE_OWNERSHIP);
    } else {
      f3.push_back(LinearResidual<3>{{p[0], p[1], p[2]}, o, e->path_loss_db});
      cost = &c3.emplace_back(&f3.back(), ceres::DO_NOT_TAKE_OWNERSHIP);
    }
    problem.AddResidualBlock(cost, nullptr, theta);
  }
  for (int i = 0; i < N; ++i) {
    if (std::isfinite(fit.lower[std::size_t(i)])) problem.SetParameterLowerBound(theta, i, fit.lower[std::size_t(i)]);
  }
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_QR;
  options.max_num_iterations = 50;
  options.logging_type = ceres::SILENT;
  options.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  for (double t : fit.theta) {
    if (!std::isfinite(t)) return Expected<void>::failure("least squares did not converge");
  }
  if (summary.termination_type == ceres::FAILURE) return Expected<void>::failure(summary.BriefReport());
  return Expected<void>::success();
}

/// A line PL0 + eta * 10 log10 d plus an optional third term, with a fixed
/// offset; optionally on a subset of the examples.
struct LineSpec {
  std::string suffix;  // parameter name suffix, e.g. "_los"
  std::function<bool(const LinkFeatureSet&)> select;  // which examples
};

class ConventionalModel : public PathLossModel {
 public:
  struct Spec {
    std::string name;
    std::vector<LineSpec> lines;         // one fit per line (visibility: two)
    std::function<std::size_t(const LinkFeatureSet&)> which;  // line used for a prediction
    std::string third_name;              // "" for a plain line, else the extra term's parameter
    std::function<double(const LinkFeatureSet&)> third;  // its regressor
    double third_lower = -INFINITY;
    OffsetFn offset;                     // fixed term added to the line
  };

  explicit ConventionalModel(Spec spec) : spec_(std::move(spec)) { reset(); }

  std::string name() const override { return spec_.name; }
  bool fitted() const override { return fitted_; }
  std::unique_ptr<PathLossModel> clone() const override { return std::make_unique<ConventionalModel>(*this); }

  Expected<void> fitMean(const std::vector<Example>& examples) override {
    ConventionalModel trial(*this);
    trial.reset();
    if (Expected<void> r = trial.fitAll(examples); !r) return r;
    *this = trial;  // only a successful fit replaces the model
    return Expected<void>::success();
  }

  Expected<bool> updateMean(const std::vector<Example>&, const std::vector<Example>& all, int) override {
    // the std keeps its offline scale and online corrections
    if (const Expected<void> r = fitMean(all); !r) return Expected<bool>::failure(r.error());
    return true;
  }

  double predictUnbounded(const LinkFeatureSet& f) const override {
    const LinearFit& fit = fits_[spec_.which ? spec_.which(f) : 0];
    double pl = fit.theta[0] + fit.theta[1] * tenLogD(f);
    if (!spec_.third_name.empty()) pl += fit.theta[2] * spec_.third(f);
    if (spec_.offset) pl += spec_.offset(f);
    return pl;
  }

  std::map<std::string, double> parameters() const override {
    std::map<std::string, double> p;
    for (std::size_t l = 0; l < fits_.size(); ++l) {
      for (std::size_t i = 0; i < fits_[l].names.size(); ++i) p[fits_[l].names[i]] = fits_[l].theta[i];
      p["n" + spec_.lines[l].suffix] = double(fits_[l].n);
    }
    return p;
  }

  Expected<void> save(const std::string& path) const override {
    std::ostringstream out;
    writeHeader(out, spec_.name, uncertainty_);
    out << "fitted " << (fitted_ ? 1 : 0) << "\n" << std::setprecision(17);
    for (const auto& fit : fits_) {
      out << "line " << fit.n;
      for (double t : fit.theta) out << " " << t;
      out << "\n";
    }
    out << "end\n";
    return writeFileAtomically(path, out.str());
  }

  /// Reads the fitted lines from a stream positioned after the model line.
  Expected<void> read(std::istream& in) {
    using R = Expected<void>;
    std::string k;
    int fitted = 0;
    if (!(in >> k) || k != "fitted" || !(in >> fitted)) return R::failure("corrupt header");
    for (auto& fit : fits_) {
      if (!(in >> k) || k != "line" || !(in >> fit.n)) return R::failure("missing line");
      for (double& t : fit.theta) {
        if (!(in >> t) || !std::isfinite(t)) return R::failure("corrupt parameters");
      }
    }
    if (!(in >> k) || k != "end") return R::failure("truncated");
    fitted_ = fitted != 0;
    return R::success();
  }

 private:
  void reset() {
    fits_.clear();
    for (const LineSpec& l : spec_.lines) {
      LinearFit fit;
      fit.names = {"pl0" + l.suffix + "_db", "eta" + l.suffix};
      // an untrained model is a free-space-like prior: 40 dB at 1 m, eta = 2
      fit.theta = {40.0, 2.0};
      fit.lower = {-INFINITY, -INFINITY};
      if (!spec_.third_name.empty()) {
        fit.names.push_back(spec_.third_name);
        fit.theta.push_back(0.0);
        fit.lower.push_back(spec_.third_lower);
      }
      fits_.push_back(fit);
    }
    fitted_ = false;
  }

  Expected<void> fitAll(const std::vector<Example>& examples) {
    std::vector<const Example*> all;
    for (const Example& e : examples) all.push_back(&e);
    const bool third = !spec_.third_name.empty();
    auto third_fn = spec_.third;
    PhiFn phi = [third, third_fn](const LinkFeatureSet& f, double* p) {
      p[0] = 1.0;
      p[1] = tenLogD(f);
      if (third) p[2] = third_fn(f);
    };
    OffsetFn off = spec_.offset ? spec_.offset : OffsetFn([](const LinkFeatureSet&) { return 0.0; });
    for (std::size_t l = 0; l < fits_.size(); ++l) {
      std::vector<const Example*> subset;
      for (const Example* e : all) {
        if (!spec_.lines[l].select || spec_.lines[l].select(e->features)) subset.push_back(e);
      }
      // A subset too small for its own line (e.g. no line-of-sight link at
      // all) gets the line of every example; its count says so.
      const bool own = subset.size() >= fits_[l].theta.size() + 1;
      auto r = solve(fits_[l], own ? subset : all, phi, off);
      if (!r) return Expected<void>::failure(spec_.name + ": " + r.error());
      fits_[l].n = own ? subset.size() : 0;
    }
    fitted_ = true;
    return Expected<void>::success();
  }

  Spec spec_;
  std::vector<LinearFit> fits_;
  bool fitted_ = false;
};

ConventionalModel::Spec conventionalSpec(const std::string& name) {
  ConventionalModel::Spec s;
  s.name = name;
  s.lines = {{"", nullptr}};
  if (name == "visibility") {
    s.lines = {{"_los", [](const LinkFeatureSet& f) { return f.strictly_visible; }},
               {"_nlos", [](const LinkFeatureSet& f) { return !f.strictly_visible; }}};
    s.which = [](const LinkFeatureSet& f) { return f.strictly_visible ? std::size_t(0) : std::size_t(1); };
  } else if (name == "shadowing_heuristic") {
    s.third_name = "alpha_db_per_m";
    s.third = [](const LinkFeatureSet& f) { return f.not_free_length_m; };
    s.third_lower = 0.0;
  } else if (name == "two_ray") {
    s.offset = [](const LinkFeatureSet& f) { return -f.reflection_loss_db; };
  } else if (name == "knife_edge") {
    s.offset = [](const LinkFeatureSet& f) { return f.diffraction_loss_db; };
  } else if (name == "reflection_diffraction") {
    // Filiposka & Trajanov: a clear first Fresnel zone -> two-ray; otherwise
    // diffraction, ignoring constructive reflection.
    s.offset = [](const LinkFeatureSet& f) {
      if (f.max_v <= -0.8) return -f.reflection_loss_db;
      return -std::min(f.reflection_loss_db, 0.0) + f.diffraction_loss_db;
    };
  }
  return s;
}

bool isConventional(const std::string& name) {
  const auto& n = modelNames();
  return std::find(n.begin(), n.begin() + 6, name) != n.begin() + 6;
}

// ---------------------------------------------------------------------------
// MLP models

/// The inputs of each MLP (mlpInputs), by kind: a link's inputs without a
/// look-up of the name or an allocation.
enum class MlpInputs { kNone, kVis, kVox, kRef, kDiff, kAll };

MlpInputs mlpInputsOf(const std::string& model) {
  if (model == "nn_vis") return MlpInputs::kVis;
  if (model == "nn_vox") return MlpInputs::kVox;
  if (model == "nn_ref") return MlpInputs::kRef;
  if (model == "nn_diff") return MlpInputs::kDiff;
  if (model == "nn_all") return MlpInputs::kAll;
  return MlpInputs::kNone;
}

std::size_t mlpInputCount(MlpInputs kind) {
  switch (kind) {
    case MlpInputs::kVis: return 3;
    case MlpInputs::kVox: return 5;
    case MlpInputs::kRef:
    case MlpInputs::kDiff: return 2;
    case MlpInputs::kAll: return 8;
    case MlpInputs::kNone: break;
  }
  return 0;
}

/// Writes mlpInputCount(kind) values.
void fillMlpInputs(MlpInputs kind, const LinkFeatureSet& f, double* in) {
  if (kind == MlpInputs::kNone) return;  // (no inputs: not an MLP)
  const double vis = f.strictly_visible ? 1.0 : 0.0, nvis = f.strictly_not_visible ? 1.0 : 0.0;
  in[0] = f.log10_distance;  // every MLP's first input
  switch (kind) {
    case MlpInputs::kVis:
      in[1] = vis;
      in[2] = nvis;
      return;
    case MlpInputs::kVox:
    case MlpInputs::kAll:
      in[1] = double(f.n_occupied);
      in[2] = double(f.n_maybe);
      in[3] = double(f.n_free);
      in[4] = double(f.n_unknown);
      if (kind == MlpInputs::kAll) {
        in[5] = vis;
        in[6] = nvis;
        in[7] = f.diffraction_loss_db;
      }
      return;
    case MlpInputs::kRef:
      in[1] = f.reflection_loss_db;
      return;
    case MlpInputs::kDiff:
      in[1] = f.diffraction_loss_db;
      return;
    case MlpInputs::kNone:
      return;
  }
}

class MlpModel : public PathLossModel {
 public:
  MlpModel(std::string name, const MlpParams& params)
      : name_(std::move(name)), inputs_(mlpInputsOf(name_)), mlp_(int(mlpInputCount(inputs_)), params) {}
  MlpModel(std::string name, Mlp mlp) : name_(std::move(name)), inputs_(mlpInputsOf(name_)), mlp_(std::move(mlp)) {}

  std::string name() const override { return name_; }
  bool fitted() const override { return mlp_.trained(); }
  std::unique_ptr<PathLossModel> clone() const override { return std::make_unique<MlpModel>(*this); }

  Expected<void> fitMean(const std::vector<Example>& examples) override {
    Eigen::MatrixXd X;
    Eigen::VectorXd y;
    matrices(examples, X, y);
    Mlp trial = mlp_;
    auto r = trial.train(X, y);
    if (!r) return Expected<void>::failure(name_ + ": " + r.error());
    mlp_ = trial;
    return Expected<void>::success();
  }

  Expected<bool> updateMean(const std::vector<Example>& recent, const std::vector<Example>& all, int epochs) override {
    if (recent.empty()) return false;
    // An untrained network (no starting model) gets a full fit on everything
    // so far first: a few epochs from random weights predict nonsense.
    if (!mlp_.trained()) {
      if (const Expected<void> r = fit(all.empty() ? recent : all); !r) return Expected<bool>::failure(r.error());
      return true;
    }
    // Guarded (Mlp::updateOnline): applied only if it predicts the newest
    // recent examples better. It trains on the recent examples and, first,
    // online_rehearsal times as many older ones of this mission (`all`
    // before `recent`, a seeded random draw in time order).
    std::vector<Example> ex;
    const std::size_t n_older = all.size() > recent.size() ? all.size() - recent.size() : 0;
    const std::size_t n_rehearse =
        std::min(n_older, std::size_t(std::llround(mlp_.params().online_rehearsal * double(recent.size()))));
    if (n_rehearse > 0) {
      std::mt19937_64 rng(mlp_.params().seed ^ (0xD1B54A32D192ED03ull * std::uint64_t(all.size())));
      std::sample(all.begin(), all.begin() + long(n_older), std::back_inserter(ex), n_rehearse, rng);
    }
    ex.insert(ex.end(), recent.begin(), recent.end());
    Eigen::MatrixXd X;
    Eigen::VectorXd y;
    matrices(ex, X, y);
    auto r = mlp_.updateOnline(X, y, epochs, Eigen::Index(recent.size()));  // a failure restores the weights
    if (!r) return Expected<bool>::failure(name_ + ": " + r.error());
    return r->accepted;
  }

  double predictUnbounded(const LinkFeatureSet& f) const override {
    if (!mlp_.trained()) return 40.0 + 20.0 * f.log10_distance;  // untrained: free-space-like prior
    thread_local Eigen::VectorXd x;  // (no allocation per link)
    x.resize(Eigen::Index(mlpInputCount(inputs_)));
    fillMlpInputs(inputs_, f, x.data());
    const double p = mlp_.predict(x);
    return std::isfinite(p) ? p : 40.0 + 20.0 * f.log10_distance;
  }

  Expected<void> save(const std::string& path) const override {
    std::ostringstream out;
    writeHeader(out, name_, uncertainty_);
    mlp_.write(out);
    return writeFileAtomically(path, out.str());
  }

  const Mlp& mlp() const { return mlp_; }

 private:
  void matrices(const std::vector<Example>& ex, Eigen::MatrixXd& X, Eigen::VectorXd& y) const {
    X.resize(mlp_.inputs(), Eigen::Index(ex.size()));
    y.resize(Eigen::Index(ex.size()));
    for (std::size_t i = 0; i < ex.size(); ++i) {
      const std::vector<double> in = mlpInputs(name_, ex[i].features);
      for (std::size_t k = 0; k < in.size(); ++k) X(Eigen::Index(k), Eigen::Index(i)) = in[k];
      y(Eigen::Index(i)) = ex[i].path_loss_db;
    }
  }

  std::string name_;
  MlpInputs inputs_;
  Mlp mlp_;
};

}  // namespace

Expected<void> PathLossModel::fit(const std::vector<Example>& examples) { return fit(examples, {}, 0); }

std::uint64_t PathLossModel::nextRevision() {
  static std::atomic<std::uint64_t> next{1};
  return next.fetch_add(1, std::memory_order_relaxed);
}

Expected<bool> PathLossModel::update(const std::vector<Example>& recent, const std::vector<Example>& all,
                                     int epochs) {
  Expected<bool> r = updateMean(recent, all, epochs);
  revision_ = nextRevision();  // (also when the guard kept the model: a revision too many costs one re-prediction)
  if (!r || r.value()) mean_revision_ = nextRevision();  // (kept by the guard: the same mean)
  return r;
}

Expected<void> PathLossModel::fit(const std::vector<Example>& examples, const std::vector<int>& fold, int folds) {
  Expected<void> r = fitMean(examples);
  revision_ = nextRevision();  // (after it: a fitMean may assign a whole copy of the model)
  mean_revision_ = nextRevision();
  if (!r) return r;
  std::vector<Residual> residuals;
  residuals.reserve(examples.size());
  if (folds >= 2 && fold.size() == examples.size()) {
    for (int k = 0; k < folds; ++k) {
      std::vector<Example> train;
      std::vector<std::size_t> test;
      for (std::size_t i = 0; i < examples.size(); ++i) {
        if (fold[i] == k) {
          if (!examples[i].augmented) test.push_back(i);
        } else {
          train.push_back(examples[i]);
        }
      }
      if (train.size() < 10 || test.empty()) continue;
      const std::unique_ptr<PathLossModel> m = clone();  // a fit from scratch on the other folds
      if (!m->fitMean(train)) continue;
      for (std::size_t i : test) {
        residuals.push_back({examples[i].features, examples[i].path_loss_db - m->predict(examples[i].features)});
      }
    }
  }
  if (residuals.empty()) {  // the model's own training residuals
    for (const Example& e : examples) {
      if (!e.augmented) residuals.push_back({e.features, e.path_loss_db - predict(e.features)});
    }
  }
  uncertainty_.fitOffline(residuals);
  revision_ = nextRevision();
  return r;
}

void calibrateScale(ResidualScale& scale, const Example& e, double mean_db) {
  if (std::isfinite(e.tx_power_dbm)) {
    const double thr = scale.params().link_threshold_dbm;
    const bool linked = !e.augmented && e.tx_power_dbm - e.path_loss_db >= thr;
    const ResidualScale::StdParts parts = scale.stdParts(e.features);
    scale.observeLink((e.tx_power_dbm - thr - mean_db) / parts.stdDb(), parts.unknownShare(), linked);
    scale.observeReferenceLink((e.tx_power_dbm - thr - mean_db) / scale.constantStdDb(), linked);
  }
  if (!e.augmented) scale.observe(e.features, e.path_loss_db - mean_db);
}

void PathLossModel::calibrateOnline(const Example& e) {
  calibrateScale(uncertainty_, e, predict(e.features));
  revision_ = nextRevision();
}

std::vector<double> mlpInputs(const std::string& model, const LinkFeatureSet& f) {
  const MlpInputs kind = mlpInputsOf(model);
  std::vector<double> in(mlpInputCount(kind));
  fillMlpInputs(kind, f, in.data());
  return in;
}

Expected<std::unique_ptr<PathLossModel>> makeModel(const std::string& name, const MlpParams& mlp,
                                                   const UncertaintyParams& uncertainty) {
  using Result = Expected<std::unique_ptr<PathLossModel>>;
  const auto& names = modelNames();
  if (std::find(names.begin(), names.end(), name) == names.end()) {
    std::string all;
    for (const auto& n : names) all += (all.empty() ? "" : ", ") + n;
    return Result::failure("unknown model '" + name + "' (models: " + all + ")");
  }
  for (const auto& valid : {validateParams(mlp), validateParams(uncertainty)}) {
    if (!valid) return Result::failure(valid.error());
  }
  std::unique_ptr<PathLossModel> m;
  if (isConventional(name)) {
    m = std::make_unique<ConventionalModel>(conventionalSpec(name));
  } else {
    m = std::make_unique<MlpModel>(name, mlp);
  }
  m->mutableUncertainty() = ResidualScale(uncertainty);
  return Result(std::move(m));
}

Expected<std::unique_ptr<PathLossModel>> loadModel(const std::string& path, const MlpParams& mlp,
                                                   const UncertaintyParams& uncertainty) {
  using Result = Expected<std::unique_ptr<PathLossModel>>;
  std::ifstream in(path);
  if (!in) return Result::failure(path + ": cannot open model file");
  std::string magic, key, name;
  std::getline(in, magic);
  if (!magic.empty() && magic.back() == '\r') magic.pop_back();
  if (magic != kMagic && magic != kMagicV1) {
    return Result::failure(path + ": not a propeml model file (this build reads " + std::string(kMagic) + " and " +
                           kMagicV1 + ")");
  }
  if (!(in >> key >> name) || key != "model") return Result::failure(path + ": no model line");
  if (const auto valid = validateParams(uncertainty); !valid) return Result::failure(valid.error());
  ResidualScale scale(uncertainty);
  if (magic == kMagic) {  // propeml-model/1 files have none: the prior
    if (const Expected<void> st = scale.read(in); !st) return Result::failure(path + ": " + st.error());
  }
  if (isConventional(name)) {
    auto m = std::make_unique<ConventionalModel>(conventionalSpec(name));
    if (const Expected<void> st = m->read(in); !st) return Result::failure(path + ": " + st.error());
    m->mutableUncertainty() = scale;
    return Result(std::move(m));
  }
  if (mlpInputs(name, LinkFeatureSet()).empty()) return Result::failure(path + ": unknown model '" + name + "'");
  auto m = Mlp::read(in, path, mlp);  // the rest of the file is the network
  if (!m) return Result::failure(m.error());
  if (m->inputs() != int(mlpInputs(name, LinkFeatureSet()).size())) {
    return Result::failure(path + ": " + name + " needs " + std::to_string(mlpInputs(name, LinkFeatureSet()).size()) +
                           " inputs, the file has " + std::to_string(m->inputs()));
  }
  auto model = std::make_unique<MlpModel>(name, m.value());
  model->mutableUncertainty() = scale;
  return Result(std::move(model));
}

}  // namespace propeml
