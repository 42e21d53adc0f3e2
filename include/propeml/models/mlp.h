#pragma once
/// @file propeml/models/mlp.h
/// A small multilayer perceptron for path-loss regression, header-only on
/// Eigen: inputs -> `layers` x `hidden` ReLU units -> 1 linear output.
/// L2 loss, Adam, mini-batches, early stopping on a validation part; inputs
/// and target z-scored with statistics learned on the training data and
/// stored with the model; deterministic for a given seed. Online updates are
/// guarded (updateOnline): applied only if they predict the newest examples
/// better.

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <iomanip>
#include <limits>
#include <numeric>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "propeml/common/expected.h"
#include "propeml/io/io.h"
#include "propeml/models/mlp_params.h"

#if defined(__SSE__) || defined(_M_X64)
#include <xmmintrin.h>
#define PROPEML_HAS_MXCSR 1
#endif

namespace propeml {

/// While alive, denormal floats are flushed to zero (x86 MXCSR FTZ + DAZ;
/// a no-op elsewhere). Adam's moment estimates of dead ReLU units decay
/// geometrically into the denormal range, where every operation costs ~100
/// cycles; their value there is irrelevant (they are divided by
/// sqrt(v) + epsilon).
class FlushDenormals {
 public:
#ifdef PROPEML_HAS_MXCSR
  FlushDenormals() : saved_(_mm_getcsr()) { _mm_setcsr(saved_ | 0x8040u); }
  ~FlushDenormals() { _mm_setcsr(saved_); }

 private:
  unsigned saved_;
#else
  FlushDenormals() = default;
#endif
 public:
  FlushDenormals(const FlushDenormals&) = delete;
  FlushDenormals& operator=(const FlushDenormals&) = delete;
};

class Mlp {
 public:
  using Matrix = Eigen::MatrixXf;  // columns are samples
  using Vector = Eigen::VectorXf;

  Mlp() = default;
  /// Throws ParamError on bad params or n_inputs outside [1, 1024].
  Mlp(int n_inputs, const MlpParams& params) : params_(params), n_in_(n_inputs) {
    params_.validate();
    if (n_inputs < 1 || n_inputs > 1024) throw paramError("mlp.n_inputs", n_inputs, "must be in [1, 1024]");
    x_mean_ = Vector::Zero(n_in_);
    x_std_ = Vector::Ones(n_in_);
    initWeights();
  }

  int inputs() const { return n_in_; }
  const MlpParams& params() const { return params_; }
  bool trained() const { return trained_; }

  /// Trains from fresh weights: learns the z-scores on X (n_inputs x N) and
  /// y (N), holds out validation_fraction for early stopping, and keeps the
  /// weights of the best validation epoch. Returns an error for empty or
  /// non-finite data.
  Expected<MlpTrainReport> train(const Eigen::MatrixXd& X, const Eigen::VectorXd& y) {
    if (const auto st = checkData(X, y); !st) return Expected<MlpTrainReport>::failure(st.error());
    learnScaling(X, y);
    initWeights();
    resetAdam();
    trained_ = true;
    return fit(X, y, params_.max_epochs, true);
  }

  /// Continues from the current weights and z-scores for `epochs` epochs on
  /// (X, y), all of it used for training (no early stopping): the online
  /// update. An untrained model is trained from scratch instead.
  Expected<MlpTrainReport> trainOnline(const Eigen::MatrixXd& X, const Eigen::VectorXd& y, int epochs) {
    if (const auto st = checkData(X, y); !st) return Expected<MlpTrainReport>::failure(st.error());
    if (epochs < 1) return Expected<MlpTrainReport>::failure("trainOnline: epochs must be >= 1");
    if (!trained_) {
      learnScaling(X, y);
      initWeights();
      resetAdam();
      trained_ = true;
    }
    return fit(X, y, epochs, false);
  }

  /// The guarded online update. The last `n_recent` columns of (X, y) are
  /// the recent examples in time order (all columns if n_recent < 0); any
  /// columns before them are older examples (rehearsal), trained on but
  /// never held back. The newest online_holdout_fraction of the recent ones
  /// are held back; a candidate copy trains up to `epochs` epochs (as
  /// trainOnline) on the other columns, its MAE on the held-back examples
  /// measured after every epoch, 0 epochs (the current model) included. The
  /// update is applied only if the best epoch count beats the current
  /// model's held-back MAE by more than online_min_gain_db: then the model
  /// continues from its current weights for that many epochs on every
  /// column. Otherwise the model is left exactly as it was: an update that
  /// does not predict the newest examples better is not taken. With
  /// online_holdout_fraction 0 this is trainOnline(X, y, epochs); an
  /// untrained model is trained from scratch (train()) instead. Errors (bad
  /// data, divergence) leave the weights as they were.
  Expected<MlpOnlineReport> updateOnline(const Eigen::MatrixXd& X, const Eigen::VectorXd& y, int epochs,
                                         Eigen::Index n_recent = -1) {
    using R = Expected<MlpOnlineReport>;
    if (const auto st = checkData(X, y); !st) return R::failure(st.error());
    if (epochs < 1) return R::failure("updateOnline: epochs must be >= 1");
    const Eigen::Index N = X.cols();
    if (n_recent < 0 || n_recent > N) n_recent = N;
    MlpOnlineReport rep;
    if (!trained_ || params_.online_holdout_fraction <= 0.0) {
      auto r = trained_ ? trainOnline(X, y, epochs) : train(X, y);
      if (!r) return R::failure(r.error());
      rep.accepted = true;
      rep.epochs = r->epochs;
      rep.n_train = std::size_t(N);
      return rep;
    }
    const Eigen::Index n_hold =
        std::max<Eigen::Index>(1, Eigen::Index(std::llround(params_.online_holdout_fraction * double(n_recent))));
    if (n_recent < 1 || n_hold >= N) return rep;  // too few examples to judge an update: none
    const Eigen::Index n_train = N - n_hold;
    rep.n_train = std::size_t(n_train);
    rep.n_holdout = std::size_t(n_hold);
    const Eigen::MatrixXd Xt = X.leftCols(n_train), Xh = X.rightCols(n_hold);
    const Eigen::VectorXd yt = y.head(n_train), yh = y.tail(n_hold);
    auto holdoutMae = [&](const Mlp& m) { return (m.predict(Xh) - yh).cwiseAbs().mean(); };
    rep.holdout_mae_before = holdoutMae(*this);
    const bool before_finite = std::isfinite(rep.holdout_mae_before);
    double best = before_finite ? rep.holdout_mae_before : std::numeric_limits<double>::infinity();
    int best_epochs = 0;
    Mlp candidate = *this;
    for (int e = 1; e <= epochs; ++e) {
      if (!candidate.fit(Xt, yt, 1, false)) break;  // diverged: the epochs so far are the candidates
      const double m = holdoutMae(candidate);
      if (std::isfinite(m) && m < best) {
        best = m;
        best_epochs = e;
      }
    }
    rep.holdout_mae_after = best_epochs > 0 ? best : rep.holdout_mae_before;
    // (a current model without a finite held-back MAE loses to any finite candidate)
    if (best_epochs == 0 || (before_finite && !(best < rep.holdout_mae_before - params_.online_min_gain_db))) {
      return rep;
    }
    auto r = fit(X, y, best_epochs, false);  // restores the weights on failure
    if (!r) return R::failure(r.error());
    rep.accepted = true;
    rep.epochs = best_epochs;
    return rep;
  }

  /// Prediction for one input (n_inputs) / for columns of X.
  double predict(const Eigen::VectorXd& x) const {
    // predict(X) of one column, to the bit, in workspaces of this thread
    // (they allocate only when the sizes change: a link at a time without
    // heap traffic)
    thread_local Eigen::MatrixXd X;
    thread_local Matrix Xs;
    thread_local Forward fw;
    X = x;
    Xs = ((X.cast<float>().colwise() - x_mean_).array().colwise() / x_std_.array()).matrix();
    forward(Xs, fw);
    return double(fw.out(0)) * y_std_ + y_mean_;
  }
  Eigen::VectorXd predict(const Eigen::MatrixXd& X) const {
    Matrix Xs = standardize(X);
    Forward fw;
    forward(Xs, fw);
    return (fw.out.transpose().cast<double>().array() * y_std_ + y_mean_).matrix();
  }

  // --- raw interface (tests, benchmarks) -----------------------------------

  /// All weights as one vector (layer by layer: W, b; then the output).
  Vector parameters() const {
    std::vector<float> v;
    for (const auto& L : layers_) {
      v.insert(v.end(), L.W.data(), L.W.data() + L.W.size());
      v.insert(v.end(), L.b.data(), L.b.data() + L.b.size());
    }
    return Eigen::Map<const Vector>(v.data(), Eigen::Index(v.size()));
  }
  void setParameters(const Vector& p) {
    Eigen::Index k = 0;
    for (auto& L : layers_) {
      L.W = Eigen::Map<const Matrix>(p.data() + k, L.W.rows(), L.W.cols());
      k += L.W.size();
      L.b = Eigen::Map<const Vector>(p.data() + k, L.b.size());
      k += L.b.size();
    }
  }
  /// Mean squared error on standardized data Xs (n_inputs x B) and
  /// standardized targets ys, and its gradient w.r.t. parameters().
  double lossAndGradient(const Matrix& Xs, const Vector& ys, Vector* grad) {
    Forward fw;
    forward(Xs, fw);
    const Eigen::Index B = Xs.cols();
    Eigen::RowVectorXf err = fw.out - ys.transpose();
    const double loss = err.squaredNorm() / double(B);
    if (grad) {
      backward(fw, (2.0f / float(B)) * err);
      std::vector<float> v;
      for (const auto& L : layers_) {
        v.insert(v.end(), L.dW.data(), L.dW.data() + L.dW.size());
        v.insert(v.end(), L.db.data(), L.db.data() + L.db.size());
      }
      *grad = Eigen::Map<const Vector>(v.data(), Eigen::Index(v.size()));
    }
    return loss;
  }
  /// One Adam step on a standardized batch; returns the batch loss.
  double adamStep(const Matrix& Xs, const Vector& ys) {
    const FlushDenormals ftz;
    Forward& fw = work_;
    forward(Xs, fw);
    const Eigen::Index B = Xs.cols();
    Eigen::RowVectorXf& err = err_;  // workspace: no allocation per step
    err.noalias() = fw.out - ys.transpose();
    const double loss = double(err.squaredNorm()) / double(B);
    err *= 2.0f / float(B);
    backward(fw, err);
    ++adam_t_;
    const float lr = float(params_.learning_rate);
    const float b1 = float(params_.beta1), b2 = float(params_.beta2), eps = float(params_.epsilon);
    const float c1 = 1.0f - std::pow(b1, float(adam_t_));
    const float c2 = 1.0f - std::pow(b2, float(adam_t_));
    for (auto& L : layers_) {
      L.mW = b1 * L.mW + (1 - b1) * L.dW;
      L.vW = b2 * L.vW + (1 - b2) * L.dW.cwiseAbs2();
      L.W.array() -= lr * (L.mW.array() / c1) / ((L.vW.array() / c2).sqrt() + eps);
      L.mb = b1 * L.mb + (1 - b1) * L.db;
      L.vb = b2 * L.vb + (1 - b2) * L.db.cwiseAbs2();
      L.b.array() -= lr * (L.mb.array() / c1) / ((L.vb.array() / c2).sqrt() + eps);
    }
    return loss;
  }
  /// X standardized with the stored z-scores.
  Matrix standardize(const Eigen::MatrixXd& X) const {
    return ((X.cast<float>().colwise() - x_mean_).array().colwise() / x_std_.array()).matrix();
  }
  Vector standardizeTarget(const Eigen::VectorXd& y) const {
    return ((y.array() - y_mean_) / y_std_).cast<float>().matrix();
  }

  // --- files ------------------------------------------------------------------

  /// Writes the model as a versioned text file, atomically (temp + rename):
  /// an existing model is never left half-written (writeFileAtomically:
  /// "<path>: cannot write" / "<path>: cannot replace").
  Expected<void> save(const std::string& path) const {
    std::ostringstream out;
    write(out);
    return writeFileAtomically(path, out.str());
  }

  /// The text form of save(), to a stream.
  void write(std::ostream& out) const {
    out << std::setprecision(9);
    out << kMagic << "\n";
    out << "inputs " << n_in_ << "\nhidden " << params_.hidden << "\nlayers " << params_.layers << "\n";
    out << "trained " << (trained_ ? 1 : 0) << "\n";
    out << std::setprecision(17) << "target " << y_mean_ << " " << y_std_ << "\n" << std::setprecision(9);
    out << "x_mean";
    for (int i = 0; i < n_in_; ++i) out << " " << x_mean_(i);
    out << "\nx_std";
    for (int i = 0; i < n_in_; ++i) out << " " << x_std_(i);
    const Vector p = parameters();
    out << "\nparameters " << p.size();
    for (Eigen::Index i = 0; i < p.size(); ++i) out << " " << p(i);
    out << "\nend\n";
  }

  /// Reads a file written by save(). A corrupt, truncated or mismatched file
  /// (wrong magic/version, a count that does not match, a non-finite number)
  /// is refused with a message naming the file. `params` supplies the
  /// training settings (hidden/layers come from the file).
  static Expected<Mlp> load(const std::string& path, MlpParams params = MlpParams()) {
    std::ifstream in(path);
    if (!in) return Expected<Mlp>::failure(path + ": cannot open model file");
    return read(in, path, params);
  }

  /// The text form of load(), from a stream; `name` is used in messages.
  static Expected<Mlp> read(std::istream& in, const std::string& name, MlpParams params = MlpParams()) {
    using Result = Expected<Mlp>;
    std::string magic;
    if (!(in >> magic) || magic != kMagic) return Result::failure(name + ": not a " + std::string(kMagic) + " file");
    auto expect = [&](const char* key) {
      std::string k;
      return static_cast<bool>(in >> k) && k == key;
    };
    int n_in = 0, trained = 0;
    double y_mean = 0, y_std = 0;
    if (!expect("inputs") || !(in >> n_in) || !expect("hidden") || !(in >> params.hidden) || !expect("layers") ||
        !(in >> params.layers) || !expect("trained") || !(in >> trained) || !expect("target") || !(in >> y_mean) ||
        !(in >> y_std)) {
      return Result::failure(name + ": corrupt model header");
    }
    // Everything is read and checked before the network is built: a header
    // asking for 8 x 1024 hidden units in a 100-byte file is refused at once
    // (building first took seconds and 100+ MB; found by fuzzing).
    if (const auto valid = validateParams(params); !valid) return Result::failure(name + ": " + valid.error());
    if (n_in < 1 || n_in > 1024) return Result::failure(name + ": inputs must be in [1, 1024]");
    auto readVec = [&](const char* key, Vector& v, Eigen::Index n) {
      if (!expect(key)) return false;
      v.resize(n);
      for (Eigen::Index i = 0; i < n; ++i) {
        if (!(in >> v(i)) || !std::isfinite(v(i))) return false;
      }
      return true;
    };
    Vector x_mean, x_std;
    if (!readVec("x_mean", x_mean, n_in) || !readVec("x_std", x_std, n_in)) {
      return Result::failure(name + ": corrupt input statistics");
    }
    const Eigen::Index h = params.hidden;  // inputs -> layers x hidden -> 1, weights and biases
    const Eigen::Index expected_params = h * (n_in + 1) + Eigen::Index(params.layers - 1) * h * (h + 1) + h + 1;
    Eigen::Index n_params = 0;
    if (!expect("parameters") || !(in >> n_params) || n_params != expected_params) {
      return Result::failure(name + ": parameter count does not match the architecture");
    }
    Vector p(n_params);
    for (Eigen::Index i = 0; i < n_params; ++i) {
      if (!(in >> p(i)) || !std::isfinite(p(i))) return Result::failure(name + ": corrupt or truncated weights");
    }
    if (!expect("end")) return Result::failure(name + ": truncated model file");
    if (!std::isfinite(y_mean) || !(y_std > 0) || !(x_std.array() > 0).all()) {
      return Result::failure(name + ": corrupt scaling");
    }
    Mlp m(int(n_in), params);
    if (m.parameters().size() != n_params) return Result::failure(name + ": parameter count does not match the architecture");
    m.x_mean_ = x_mean;
    m.x_std_ = x_std;
    m.setParameters(p);
    m.y_mean_ = y_mean;
    m.y_std_ = y_std;
    m.trained_ = trained != 0;
    return m;
  }

  static constexpr const char* kMagic = "propeml-mlp/1";

 private:
  struct Layer {
    Matrix W;  // out x in
    Vector b;
    Matrix dW, mW, vW;
    Vector db, mb, vb;
  };
  struct Forward {
    std::vector<Matrix> a;  // a[0] = input, a[k] = relu(z[k]) of hidden layer k
    Eigen::RowVectorXf out;
  };

  static Expected<void> checkData(const Eigen::MatrixXd& X, const Eigen::VectorXd& y) {
    using R = Expected<void>;
    if (X.cols() == 0) return R::failure("no training data");
    if (X.cols() != y.size()) {
      return R::failure("X has " + std::to_string(X.cols()) + " samples, y " + std::to_string(y.size()));
    }
    if (!X.allFinite() || !y.allFinite()) return R::failure("training data is not finite");
    return R::success();
  }

  void learnScaling(const Eigen::MatrixXd& X, const Eigen::VectorXd& y) {
    const Eigen::VectorXd mean = X.rowwise().mean();
    Eigen::VectorXd var = ((X.colwise() - mean).array().square().rowwise().sum() / double(X.cols())).matrix();
    x_mean_ = mean.cast<float>();
    x_std_.resize(n_in_);
    for (int i = 0; i < n_in_; ++i) {
      // a constant input carries nothing: centred, not scaled
      x_std_(i) = var(i) > 1e-12 ? float(std::sqrt(var(i))) : 1.0f;
    }
    y_mean_ = y.mean();
    const double yv = (y.array() - y_mean_).square().mean();
    y_std_ = yv > 1e-12 ? std::sqrt(yv) : 1.0;
  }

  void initWeights() {
    std::mt19937_64 rng(params_.seed);
    layers_.clear();
    int in = n_in_;
    for (int l = 0; l <= params_.layers; ++l) {
      const int out = l < params_.layers ? params_.hidden : 1;
      Layer L;
      // He initialisation for ReLU layers, Glorot-like for the output
      std::normal_distribution<float> N(0.0f, std::sqrt((l < params_.layers ? 2.0f : 1.0f) / float(in)));
      L.W.resize(out, in);
      for (Eigen::Index i = 0; i < L.W.size(); ++i) L.W.data()[i] = N(rng);
      L.b = Vector::Zero(out);
      layers_.push_back(L);
      in = out;
    }
    resetAdam();
  }

  void resetAdam() {
    for (auto& L : layers_) {
      L.dW = L.mW = L.vW = Matrix::Zero(L.W.rows(), L.W.cols());
      L.db = L.mb = L.vb = Vector::Zero(L.b.size());
    }
    adam_t_ = 0;
  }

  void forward(const Matrix& Xs, Forward& fw) const {
    fw.a.resize(layers_.size());
    fw.a[0] = Xs;  // kept for the backward pass (a copy: the caller's batch may change)
    for (std::size_t l = 0; l + 1 < layers_.size(); ++l) {
      fw.a[l + 1].noalias() = layers_[l].W * fw.a[l];
      fw.a[l + 1] = (fw.a[l + 1].colwise() + layers_[l].b).cwiseMax(0.0f);
    }
    const Layer& o = layers_.back();
    fw.out.noalias() = o.W * fw.a.back();
    fw.out.array() += o.b(0);
  }

  /// Gradients of the loss given d(loss)/d(out) (1 x B). Uses member
  /// workspaces, one per layer, so that a training step allocates nothing.
  void backward(const Forward& fw, const Eigen::RowVectorXf& dout) {
    deltas_.resize(layers_.size());
    back_.resize(layers_.size());
    deltas_.back() = dout;  // 1 x B
    for (std::size_t l = layers_.size(); l-- > 0;) {
      Layer& L = layers_[l];
      const Matrix& delta = deltas_[l];
      L.dW.noalias() = delta * fw.a[l].transpose();
      L.db = delta.rowwise().sum();
      if (l == 0) break;
      back_[l - 1].noalias() = L.W.transpose() * delta;
      // ReLU derivative, as a plain loop the compiler vectorises
      Matrix& next = deltas_[l - 1];
      next.resize(back_[l - 1].rows(), back_[l - 1].cols());
      // relu'(z) = 1 where a = relu(z) > 0; a >= 0, so min(a * 1e30, 1) is that
      // mask, in arithmetic Eigen vectorises (a comparison and select is scalar here).
      next.array() = back_[l - 1].array() * (fw.a[l].array() * 1e30f).min(1.0f);
    }
  }

  double mse(const Matrix& Xs, const Vector& ys) const {
    if (Xs.cols() == 0) return std::numeric_limits<double>::quiet_NaN();
    Forward fw;
    forward(Xs, fw);
    return double((fw.out - ys.transpose()).squaredNorm()) / double(Xs.cols()) * y_std_ * y_std_;
  }

  /// Runs fitEpochs; if training diverges, the weights before it are restored.
  Expected<MlpTrainReport> fit(const Eigen::MatrixXd& X, const Eigen::VectorXd& y, int epochs, bool early_stop) {
    const Vector before = parameters();
    auto r = fitEpochs(X, y, epochs, early_stop);
    if (!r) setParameters(before);
    return r;
  }

  Expected<MlpTrainReport> fitEpochs(const Eigen::MatrixXd& X, const Eigen::VectorXd& y, int epochs,
                                     bool early_stop) {
    const Matrix Xs = standardize(X);
    const Vector ys = standardizeTarget(y);
    std::mt19937_64 rng(params_.seed ^ (0x9E3779B97F4A7C15ull * std::uint64_t(adam_t_ + 1)));
    std::vector<Eigen::Index> idx(std::size_t(Xs.cols()));
    std::iota(idx.begin(), idx.end(), Eigen::Index(0));
    std::shuffle(idx.begin(), idx.end(), rng);
    Eigen::Index n_val = early_stop ? Eigen::Index(std::floor(params_.validation_fraction * double(idx.size()))) : 0;
    if (Eigen::Index(idx.size()) - n_val < 1) n_val = 0;
    std::vector<Eigen::Index> val(idx.begin(), idx.begin() + n_val), tr(idx.begin() + n_val, idx.end());
    auto gather = [&](const std::vector<Eigen::Index>& ids, Matrix& Xo, Vector& yo) {
      Xo.resize(Xs.rows(), Eigen::Index(ids.size()));
      yo.resize(Eigen::Index(ids.size()));
      for (std::size_t i = 0; i < ids.size(); ++i) {
        Xo.col(Eigen::Index(i)) = Xs.col(ids[i]);
        yo(Eigen::Index(i)) = ys(ids[i]);
      }
    };
    Matrix Xv, Xt, Xb;
    Vector yv, yt, yb;
    gather(val, Xv, yv);
    gather(tr, Xt, yt);
    MlpTrainReport rep;
    double best = std::numeric_limits<double>::infinity();
    Vector best_params = parameters();
    int since_best = 0;
    const Eigen::Index B = std::min<Eigen::Index>(params_.batch_size, Xt.cols());
    std::vector<Eigen::Index> order(std::size_t(Xt.cols()));
    std::iota(order.begin(), order.end(), Eigen::Index(0));
    for (int e = 0; e < epochs; ++e) {
      std::shuffle(order.begin(), order.end(), rng);
      for (Eigen::Index s = 0; s < Xt.cols(); s += B) {
        const Eigen::Index n = std::min(B, Xt.cols() - s);
        Xb.resize(Xt.rows(), n);
        yb.resize(n);
        for (Eigen::Index i = 0; i < n; ++i) {
          Xb.col(i) = Xt.col(order[std::size_t(s + i)]);
          yb(i) = yt(order[std::size_t(s + i)]);
        }
        adamStep(Xb, yb);
      }
      rep.epochs = e + 1;
      if (n_val > 0) {
        const double v = mse(Xv, yv);
        if (v < best - 1e-9) {
          best = v;
          best_params = parameters();
          since_best = 0;
        } else if (++since_best >= params_.patience) {
          rep.early_stopped = true;
          break;
        }
      }
    }
    if (n_val > 0) setParameters(best_params);
    rep.train_mse = mse(Xt, yt);
    rep.validation_mse = n_val > 0 ? mse(Xv, yv) : std::numeric_limits<double>::quiet_NaN();
    if (!std::isfinite(rep.train_mse)) return Expected<MlpTrainReport>::failure("training diverged (non-finite loss)");
    return rep;
  }

  MlpParams params_;
  int n_in_ = 0;
  std::vector<Layer> layers_;
  Vector x_mean_, x_std_;
  double y_mean_ = 0.0, y_std_ = 1.0;
  bool trained_ = false;
  long adam_t_ = 0;
  Forward work_;  // workspaces of adamStep (not state: copies need not share them)
  Eigen::RowVectorXf err_;
  std::vector<Matrix> deltas_, back_;
};

}  // namespace propeml
