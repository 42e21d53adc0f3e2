// Model sets on disk, all or nothing (model_store.h): a save killed at any
// point leaves the old set or the new one, a failed save leaves the old set
// and the models in memory, a saved set predicts exactly as before, and the
// plain directories written before the manifest still load.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <fstream>
#include <random>
#include <thread>

#include "propeml/models/model_store.h"
#include "propeml/learning/online_learner.h"
#include "test_util.h"

namespace propeml {
namespace {

/// Links over a range of distances and classes (the probes of a set).
std::vector<LinkFeatureSet> probes() {
  std::vector<LinkFeatureSet> out;
  for (int i = 0; i < 40; ++i) {
    LinkFeatureSet f;
    f.distance_m = 1.0 + 5.0 * i;
    f.log10_distance = std::log10(f.distance_m);
    f.strictly_visible = i % 3 == 0;
    f.strictly_not_visible = i % 3 == 1;
    f.n_free = 2 * i;
    f.n_occupied = i % 5;
    f.n_unknown = i % 7;
    f.not_free_length_m = 0.5 * (i % 7);
    f.reflection_loss_db = -0.3 * (i % 9);
    f.max_v = -1.0 + 0.1 * i;
    f.diffraction_loss_db = 0.4 * i;
    out.push_back(f);
  }
  return out;
}

/// A set fitted on a log-distance environment (PL0, eta); MLPs: few epochs.
ModelSet trainedSet(double pl0, double eta, std::uint64_t seed) {
  MlpParams mlp;
  mlp.max_epochs = 5;
  mlp.seed = seed;
  auto s = ModelSet::create(mlp);
  EXPECT_TRUE(s.ok()) << s.error();
  std::mt19937 rng{std::uint32_t(seed)};
  std::normal_distribution<double> noise(0.0, 2.0);
  std::vector<Example> ex;
  for (const LinkFeatureSet& f : probes()) {
    for (int k = 0; k < 5; ++k) ex.push_back({f, pl0 + 10.0 * eta * f.log10_distance + noise(rng)});
  }
  for (auto& m : s.value().models()) {
    auto r = m->fit(ex);
    EXPECT_TRUE(r.ok()) << m->name() << ": " << r.error();
  }
  return std::move(s.value());
}

std::vector<double> predictions(const ModelSet& s) {
  std::vector<double> out;
  for (const auto& m : s.models()) {
    for (const LinkFeatureSet& f : probes()) out.push_back(m->predict(f));
  }
  return out;
}

/// Which set the loaded models are: 0 (a), 1 (b), -1 a mix or neither.
int whichSet(const ModelSet& loaded, const ModelSet& a, const ModelSet& b) {
  const std::vector<double> p = predictions(loaded);
  if (p == predictions(a)) return 0;
  if (p == predictions(b)) return 1;
  return -1;
}

TEST(ModelStore, ASavedSetPredictsExactlyAsBefore) {
  const auto tmp = test::tempDir();
  const std::string dir = tmp / "models";  // created by the save
  const ModelSet a = trainedSet(40.0, 2.5, 3);
  ASSERT_EQ(saveModelSet(a, dir).error(), "");
  auto loaded = loadModelSet(dir);
  ASSERT_TRUE(loaded.ok()) << loaded.error();
  ASSERT_EQ(loaded->models().size(), modelNames().size());
  for (std::size_t i = 0; i < a.models().size(); ++i) {
    EXPECT_EQ(loaded->models()[i]->name(), a.models()[i]->name());
    EXPECT_EQ(loaded->models()[i]->fitted(), a.models()[i]->fitted());
    EXPECT_EQ(loaded->models()[i]->parameters(), a.models()[i]->parameters());
  }
  EXPECT_EQ(predictions(loaded.value()), predictions(a));  // bit for bit
  // The layout: a manifest naming one set directory.
  struct stat st {};
  EXPECT_EQ(::stat((dir + "/models.manifest").c_str(), &st), 0);
  auto committed = committedModelSetDirectory(dir);
  ASSERT_TRUE(committed.ok()) << committed.error();
  EXPECT_EQ(committed.value(), dir + "/set-1");
  // missing parents are made (--save-models build/models/mine_seed1 in a fresh checkout)
  const std::string nested = tmp / "a/b/models";
  ASSERT_EQ(saveModelSet(a, nested).error(), "");
  auto again = loadModelSet(nested);
  ASSERT_TRUE(again.ok()) << again.error();
  EXPECT_EQ(predictions(again.value()), predictions(a));
}

TEST(ModelStore, PlainDirectoriesOfModelFilesStillLoad) {
  // A directory as propeml wrote it before the manifest: DIR/<name>.model.
  const auto tmp = test::tempDir();  // removed at the end of the test
  const std::string dir = tmp;
  const ModelSet a = trainedSet(40.0, 2.5, 3), b = trainedSet(55.0, 3.5, 4);
  ASSERT_EQ(a.save(dir).error(), "");
  auto loaded = loadModelSet(dir);
  ASSERT_TRUE(loaded.ok()) << loaded.error();
  EXPECT_EQ(whichSet(loaded.value(), a, b), 0);
  // The first save into it commits a manifest; the stale top-level files go.
  ASSERT_EQ(saveModelSet(b, dir).error(), "");
  loaded = loadModelSet(dir);
  ASSERT_TRUE(loaded.ok()) << loaded.error();
  EXPECT_EQ(whichSet(loaded.value(), a, b), 1);
  struct stat st {};
  for (const auto& n : modelNames()) EXPECT_NE(::stat((dir + "/" + n + ".model").c_str(), &st), 0) << n;
}

TEST(ModelStore, OldSetsAreRemovedButThePreviousOne) {
  const auto tmp = test::tempDir();  // removed at the end of the test
  const std::string dir = tmp;
  const ModelSet a = trainedSet(40.0, 2.5, 3), b = trainedSet(55.0, 3.5, 4);
  for (int i = 0; i < 4; ++i) ASSERT_EQ(saveModelSet(i % 2 ? b : a, dir).error(), "");
  struct stat st {};
  EXPECT_NE(::stat((dir + "/set-2").c_str(), &st), 0);
  EXPECT_EQ(::stat((dir + "/set-3").c_str(), &st), 0);  // the previous set: a reader may be on it
  EXPECT_EQ(::stat((dir + "/set-4").c_str(), &st), 0);
  auto loaded = loadModelSet(dir);
  ASSERT_TRUE(loaded.ok()) << loaded.error();
  EXPECT_EQ(whichSet(loaded.value(), a, b), 1);
}

TEST(ModelStore, AChangedFileOfTheCommittedSetIsAnError) {
  const auto tmp = test::tempDir();  // removed at the end of the test
  const std::string dir = tmp;
  ASSERT_EQ(saveModelSet(trainedSet(40.0, 2.5, 3), dir).error(), "");
  {
    std::ofstream out(dir + "/set-1/two_ray.model", std::ios::app);
    out << "# changed\n";
  }
  auto loaded = loadModelSet(dir);
  ASSERT_FALSE(loaded.ok());
  EXPECT_NE(loaded.error().find("two_ray.model"), std::string::npos) << loaded.error();
  EXPECT_NE(loaded.error().find("manifest"), std::string::npos) << loaded.error();
}

// A child process saves set a and set b alternately into one directory and is
// killed with SIGKILL at a random moment; 100 times. Every time the directory
// loads, and holds a or b, never a mix.
TEST(ModelStore, ASaveKilledAtAnyPointLeavesTheOldOrTheNewSet) {
  const auto tmp = test::tempDir();  // removed at the end of the test
  const std::string dir = tmp;
  const ModelSet a = trainedSet(40.0, 2.5, 3), b = trainedSet(55.0, 3.5, 4);
  ASSERT_EQ(a.save(dir).error(), "");  // start from the plain layout: its first commit is killed too
  // How long one save takes here (sets the range of the kill times).
  const auto probe_tmp = test::tempDir();
  const std::string probe_dir = probe_tmp;
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < 5; ++i) ASSERT_EQ(saveModelSet(i % 2 ? b : a, probe_dir).error(), "");
  const double save_us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count() / 5;
  std::mt19937 rng(13);
  std::uniform_real_distribution<double> delay_us(0.0, 2.5 * save_us);
  int seen[2] = {0, 0};
  for (int round = 0; round < 100; ++round) {
    const pid_t pid = ::fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      for (int i = 0;; ++i) {
        if (!saveModelSet((i + round) % 2 ? b : a, dir)) ::_exit(3);
      }
    }
    std::this_thread::sleep_for(std::chrono::microseconds(long(delay_us(rng))));
    ::kill(pid, SIGKILL);
    int status = 0;
    ASSERT_EQ(::waitpid(pid, &status, 0), pid);
    ASSERT_TRUE(WIFSIGNALED(status)) << "the saving child stopped by itself (a save failed), round " << round;
    auto loaded = loadModelSet(dir);
    ASSERT_TRUE(loaded.ok()) << "round " << round << ": " << loaded.error();
    const int w = whichSet(loaded.value(), a, b);
    ASSERT_NE(w, -1) << "round " << round << ": a mix of the two sets";
    ++seen[w];
  }
  // Both sets were seen: the kills landed at different points of the saves.
  EXPECT_GT(seen[0], 0);
  EXPECT_GT(seen[1], 0);
}

// Unwritable targets: a path under a regular file, and a full disk (a file
// size limit in a child process: works as root too, where permissions do not
// stop writes). An error, the old set stays on disk, the learner's models
// stay in memory.
TEST(ModelStore, AnUnwritableTargetIsAnErrorAndTheOldSetStays) {
  const auto tmp = test::tempDir();  // removed at the end of the test
  const std::string root = tmp;
  { std::ofstream(root + "/file") << "x"; }
  const ModelSet a = trainedSet(40.0, 2.5, 3), b = trainedSet(55.0, 3.5, 4);
  EXPECT_NE(saveModelSet(a, root + "/file/models").error(), "");
  EXPECT_NE(saveModelSet(a, root + "/file").error(), "");
  EXPECT_NE(saveModelSet(a, "").error(), "");

  const std::string dir = root + "/models";
  ASSERT_EQ(saveModelSet(a, dir).error(), "");
  for (const rlim_t limit : {rlim_t(0), rlim_t(64), rlim_t(1500)}) {
    const pid_t pid = ::fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      ::signal(SIGXFSZ, SIG_IGN);  // write() then fails with EFBIG, as on a full disk
      const rlimit rl{limit, limit};
      ::setrlimit(RLIMIT_FSIZE, &rl);
      ::_exit(saveModelSet(b, dir).ok() ? 1 : 0);
    }
    int status = 0;
    ASSERT_EQ(::waitpid(pid, &status, 0), pid);
    ASSERT_TRUE(WIFEXITED(status));
    EXPECT_EQ(WEXITSTATUS(status), 0) << "a save with a " << limit << "-byte file limit succeeded";
    auto loaded = loadModelSet(dir);
    ASSERT_TRUE(loaded.ok()) << loaded.error();
    EXPECT_EQ(whichSet(loaded.value(), a, b), 0) << "limit " << limit;
  }

  // The learner: a failed save is an error and its models stay.
  LearningParams lp;
  lp.models_directory = dir;
  auto learner = OnlineLearner::create(lp);
  ASSERT_TRUE(learner.ok()) << learner.error();
  const std::vector<double> before = predictions(*learner.value()->models());
  EXPECT_EQ(before, predictions(a));
  EXPECT_NE(learner.value()->save(root + "/file/models").error(), "");
  EXPECT_EQ(predictions(*learner.value()->models()), before);
  // and a good save is a manifest set that a new learner starts from, predicting the same
  const std::string again = root + "/again";
  ASSERT_EQ(learner.value()->save(again).error(), "");
  EXPECT_TRUE(committedModelSetDirectory(again).ok());
  lp.models_directory = again;
  auto restarted = OnlineLearner::create(lp);
  ASSERT_TRUE(restarted.ok()) << restarted.error();
  EXPECT_EQ(predictions(*restarted.value()->models()), before);
  // load(): a failed load keeps the models
  EXPECT_NE(learner.value()->load(root + "/file").error(), "");
  EXPECT_EQ(predictions(*learner.value()->models()), before);
}

}  // namespace
}  // namespace propeml
