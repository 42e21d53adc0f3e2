#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <random>

#include "propeml/models/mlp.h"
#include "test_util.h"

namespace propeml {
namespace {

/// y = 3 sin(x0) + x1^2 - 2 x2 on [-2, 2]^3.
void knownFunction(int n, std::uint32_t seed, Eigen::MatrixXd& X, Eigen::VectorXd& y) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-2, 2);
  X.resize(3, n);
  y.resize(n);
  for (int i = 0; i < n; ++i) {
    X.col(i) << u(rng), u(rng), u(rng);
    y(i) = 3 * std::sin(X(0, i)) + X(1, i) * X(1, i) - 2 * X(2, i) + 80.0;
  }
}

TEST(Mlp, GradientMatchesFiniteDifferences) {
  MlpParams p;
  p.hidden = 7;
  p.layers = 2;
  Mlp m(3, p);
  Eigen::MatrixXd X;
  Eigen::VectorXd y;
  knownFunction(20, 1, X, y);
  ASSERT_TRUE(m.train(X, y));  // sets the z-scores; any weights will do
  const Mlp::Matrix Xs = m.standardize(X);
  const Mlp::Vector ys = m.standardizeTarget(y);
  Mlp::Vector g;
  m.lossAndGradient(Xs, ys, &g);
  const Mlp::Vector p0 = m.parameters();
  ASSERT_EQ(g.size(), p0.size());
  int checked = 0;
  for (Eigen::Index i = 0; i < p0.size(); i += 3) {
    Mlp::Vector q = p0;
    const float h = 1e-2f;
    q(i) += h;
    m.setParameters(q);
    const double up = m.lossAndGradient(Xs, ys, nullptr);
    q(i) -= 2 * h;
    m.setParameters(q);
    const double down = m.lossAndGradient(Xs, ys, nullptr);
    const double fd = (up - down) / (2 * h);
    EXPECT_NEAR(g(i), fd, 2e-3 + 2e-2 * std::fabs(fd)) << "parameter " << i;
    ++checked;
  }
  m.setParameters(p0);
  EXPECT_GT(checked, 20);
}

TEST(Mlp, AdamFitsAKnownFunction) {
  MlpParams p;
  p.hidden = 32;
  p.batch_size = 64;
  p.max_epochs = 300;
  p.patience = 30;
  Mlp m(3, p);
  Eigen::MatrixXd X, Xt;
  Eigen::VectorXd y, yt;
  knownFunction(3000, 2, X, y);
  knownFunction(500, 3, Xt, yt);
  const double var = (yt.array() - yt.mean()).square().mean();
  auto r = m.train(X, y);
  ASSERT_TRUE(r) << r.error();
  const double test_mse = (m.predict(Xt) - yt).squaredNorm() / double(yt.size());
  EXPECT_LT(test_mse, 0.05 * var) << "variance " << var;  // explains > 95 % of the variance
  EXPECT_LT(r->validation_mse, 0.05 * var);
}

TEST(Mlp, OneInputPredictsAsABatchOfOneToTheBitWhateverCameBeforeOnTheThread) {
  Eigen::MatrixXd X;
  Eigen::VectorXd y;
  knownFunction(200, 21, X, y);
  MlpParams p;
  p.max_epochs = 20;
  Mlp narrow(3, p);
  ASSERT_TRUE(narrow.train(X, y));
  p.hidden = 40;  // a wider network on two of the inputs: other workspace sizes on the same thread
  p.layers = 2;
  Mlp wide(2, p);
  const Eigen::MatrixXd X2 = X.topRows(2);
  ASSERT_TRUE(wide.train(X2, y));
  for (Eigen::Index i = 0; i < X.cols(); ++i) {
    // (a batch of many is another product kernel: the same to ~1e-6 dB, not to the bit)
    const Eigen::MatrixXd one = X.col(i), one2 = X2.col(i);
    ASSERT_EQ(narrow.predict(Eigen::VectorXd(X.col(i))), narrow.predict(one)(0)) << i;
    ASSERT_EQ(wide.predict(Eigen::VectorXd(X2.col(i))), wide.predict(one2)(0)) << i;
  }
  EXPECT_NE(narrow.predict(Eigen::VectorXd(X.col(0))), wide.predict(Eigen::VectorXd(X2.col(0))));
}

TEST(Mlp, DeterministicForASeed) {
  Eigen::MatrixXd X;
  Eigen::VectorXd y;
  knownFunction(500, 4, X, y);
  MlpParams p;
  p.max_epochs = 20;
  Mlp a(3, p), b(3, p);
  ASSERT_TRUE(a.train(X, y));
  ASSERT_TRUE(b.train(X, y));
  EXPECT_EQ(a.parameters(), b.parameters());
  p.seed = 2;
  Mlp c(3, p);
  ASSERT_TRUE(c.train(X, y));
  EXPECT_NE(a.parameters(), c.parameters());
}

TEST(Mlp, SaveLoadRoundTripGivesIdenticalPredictions) {
  Eigen::MatrixXd X;
  Eigen::VectorXd y;
  knownFunction(400, 5, X, y);
  MlpParams p;
  p.layers = 2;
  p.hidden = 9;
  p.max_epochs = 30;
  Mlp m(3, p);
  ASSERT_TRUE(m.train(X, y));
  const auto tmp = test::tempDir();
  const std::string path = tmp / "m.txt";
  ASSERT_EQ(m.save(path).error(), "");
  auto l = Mlp::load(path);
  ASSERT_TRUE(l) << l.error();
  EXPECT_EQ(l->params().layers, 2);
  EXPECT_EQ(l->params().hidden, 9);
  const Eigen::VectorXd a = m.predict(X), b = l->predict(X);
  for (Eigen::Index i = 0; i < a.size(); ++i) ASSERT_EQ(a(i), b(i));
}

TEST(Mlp, CorruptOrMismatchedFilesAreRefused) {
  Eigen::MatrixXd X;
  Eigen::VectorXd y;
  knownFunction(100, 6, X, y);
  MlpParams p;
  p.max_epochs = 5;
  Mlp m(3, p);
  ASSERT_TRUE(m.train(X, y));
  const auto tmp = test::tempDir();
  const std::string path = tmp / "m.txt";
  ASSERT_EQ(m.save(path).error(), "");
  std::ifstream in(path);
  const std::string good((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  auto variant = [&](const std::string& text) {
    const std::string bad = tmp / "bad.txt";
    std::ofstream(bad) << text;
    return Mlp::load(bad);
  };
  EXPECT_NE(variant("").error().find("not a propeml-mlp/1 file"), std::string::npos);
  EXPECT_NE(variant("propeml-mlp/2\n").error().find("not a propeml-mlp/1"), std::string::npos);
  EXPECT_NE(variant(good.substr(0, good.size() / 2)).error().find("bad.txt"), std::string::npos);
  std::string wrong_count = good;
  wrong_count.replace(wrong_count.find("hidden 16"), 9, "hidden 15");
  EXPECT_NE(variant(wrong_count).error().find("does not match"), std::string::npos);
  std::string nan = good;
  nan.replace(nan.find("parameters ") + 16, 0, " nan");
  EXPECT_FALSE(variant(nan));
  EXPECT_FALSE(Mlp::load("/nonexistent/m.txt"));
}

TEST(Mlp, OnlineTrainingContinuesFromTheCurrentWeights) {
  Eigen::MatrixXd X, X2;
  Eigen::VectorXd y, y2;
  knownFunction(1000, 7, X, y);
  knownFunction(300, 8, X2, y2);
  y2.array() += 6.0;  // a new environment: 6 dB more loss everywhere
  MlpParams p;
  p.max_epochs = 60;
  Mlp m(3, p);
  ASSERT_TRUE(m.train(X, y));
  const double before = (m.predict(X2) - y2).cwiseAbs().mean();
  Mlp fresh = m;
  auto r = m.trainOnline(X2, y2, 10);
  ASSERT_TRUE(r) << r.error();
  EXPECT_EQ(r->epochs, 10);
  const double after = (m.predict(X2) - y2).cwiseAbs().mean();
  EXPECT_LT(after, 0.6 * before);
  // it started from the trained weights, not from scratch: one epoch changes little
  Mlp one = fresh;
  ASSERT_TRUE(one.trainOnline(X2, y2, 1));
  EXPECT_LT((one.parameters() - fresh.parameters()).norm(), 0.2 * fresh.parameters().norm());
}

TEST(Mlp, BadDataAndParametersAreErrors) {
  MlpParams p;
  p.hidden = 0;
  EXPECT_THROW(Mlp(3, p), ParamError);
  p = MlpParams();
  p.learning_rate = 0;
  EXPECT_THROW(p.validate(), ParamError);
  Mlp m(3, MlpParams());
  Eigen::MatrixXd X = Eigen::MatrixXd::Zero(3, 4);
  Eigen::VectorXd y = Eigen::VectorXd::Zero(4);
  X(1, 2) = std::nan("");
  EXPECT_FALSE(m.train(X, y));
  EXPECT_FALSE(m.train(Eigen::MatrixXd(3, 0), Eigen::VectorXd(0)));
  EXPECT_FALSE(m.train(Eigen::MatrixXd::Zero(3, 4), Eigen::VectorXd::Zero(3)));
  EXPECT_FALSE(m.trained());
}

}  // namespace
}  // namespace propeml
