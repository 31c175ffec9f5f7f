// Speed of the TIF engine's detectors and features. Datasets are CSV files in $TIF_BENCH_DATA
// (bench/compare_detectors.py writes them): <name>.csv (60,000 fit rows) and <name>_queries.csv.
// Rows are standardised first, as in the filter; scikit-learn is timed on the same rows by
// bench/sklearn_reference.py.
//   TIF_BENCH_DATA=build/bench_data build/bin/detector_bench --benchmark_format=json
#include <cstdlib>
#include <map>
#include <memory>
#include <random>
#include <string>

#include "benchmark/benchmark.h"
#include "common/csv.h"
#include "models/agent_filter.h"
#include "models/autoencoder.h"
#include "models/dynamics_model.h"
#include "models/isolation_forest.h"
#include "models/knn_index.h"
#include "models/lof.h"
#include "models/standard_scaler.h"

namespace tif {
namespace {

struct Dataset {
  Eigen::MatrixXd fit;      // standardised, n x d
  Eigen::MatrixXd queries;  // standardised with the fit statistics
};

const char* kDatasets[] = {"sim_comprehensive", "synthetic_d8", "synthetic_d24", "synthetic_d48"};

const Dataset& Load(int index) {
  static auto* cache = new std::map<int, Dataset>();
  auto it = cache->find(index);
  if (it != cache->end()) return it->second;
  const char* dir = std::getenv("TIF_BENCH_DATA");
  const std::string base = std::string(dir ? dir : "build/bench_data") + "/" + kDatasets[index];
  auto fit = ReadCsvMatrix(base + ".csv");
  auto queries = ReadCsvMatrix(base + "_queries.csv");
  Dataset d;
  if (fit.ok() && queries.ok() && fit->rows() > 0) {
    auto scaler = StandardScaler::Fit(*fit);
    d.fit = scaler->TransformRows(*fit);
    d.queries = scaler->TransformRows(*queries);
  }
  return cache->emplace(index, std::move(d)).first->second;
}

bool Ready(benchmark::State& state, const Dataset& d) {
  if (d.fit.rows() == 0) {
    state.SkipWithError("dataset missing: run bench/compare_detectors.py to generate it");
    return false;
  }
  state.SetLabel(kDatasets[state.range(0)]);
  return true;
}

void BM_LofFit(benchmark::State& state) {
  const Dataset& d = Load(static_cast<int>(state.range(0)));
  if (!Ready(state, d)) return;
  size_t memory = 0;
  for (auto _ : state) {
    auto lof = Lof::Fit(d.fit, {});
    memory = (*lof)->MemoryBytes();
    benchmark::DoNotOptimize(lof);
  }
  state.counters["memory_MB"] = memory / 1e6;
}

std::unique_ptr<Lof> FittedLof(const Dataset& d) { return *Lof::Fit(d.fit, {}); }

void BM_LofScoreSingle(benchmark::State& state) {
  const Dataset& d = Load(static_cast<int>(state.range(0)));
  if (!Ready(state, d)) return;
  const auto lof = FittedLof(d);
  Eigen::Index i = 0;
  Eigen::VectorXd x(d.queries.cols());
  for (auto _ : state) {
    x = d.queries.row(i).transpose();
    benchmark::DoNotOptimize(lof->ScoreSample(x));
    i = (i + 1) % d.queries.rows();
  }
}

void BM_LofScoreBatch1000(benchmark::State& state) {
  const Dataset& d = Load(static_cast<int>(state.range(0)));
  if (!Ready(state, d)) return;
  const auto lof = FittedLof(d);
  const Eigen::MatrixXd batch = d.queries.topRows(1000);
  for (auto _ : state) benchmark::DoNotOptimize(lof->ScoreSamples(batch));
}

// The floor to beat: an exact scan of every fit point for one query.
void BM_BruteForceKnnSingle(benchmark::State& state) {
  const Dataset& d = Load(static_cast<int>(state.range(0)));
  if (!Ready(state, d)) return;
  const Eigen::MatrixXd points = d.fit.transpose();
  std::vector<Neighbor> out;
  Eigen::Index i = 0;
  Eigen::VectorXd x(d.queries.cols());
  for (auto _ : state) {
    x = d.queries.row(i).transpose();
    BruteForceQuery(points, x.data(), 20, &out);
    benchmark::DoNotOptimize(out);
    i = (i + 1) % d.queries.rows();
  }
}

void BM_KdTreeKnnSingle(benchmark::State& state) {
  const Dataset& d = Load(static_cast<int>(state.range(0)));
  if (!Ready(state, d)) return;
  auto tree = KdTree::Build(d.fit.transpose());
  std::vector<Neighbor> out;
  Eigen::Index i = 0;
  Eigen::VectorXd x(d.queries.cols());
  for (auto _ : state) {
    x = d.queries.row(i).transpose();
    tree->Query(x.data(), 20, &out);
    benchmark::DoNotOptimize(out);
    i = (i + 1) % d.queries.rows();
  }
}

void BM_IsolationForestFit(benchmark::State& state) {
  const Dataset& d = Load(static_cast<int>(state.range(0)));
  if (!Ready(state, d)) return;
  for (auto _ : state) benchmark::DoNotOptimize(IsolationForest::Fit(d.fit, {.seed = 1}));
}

void BM_IsolationForestScoreSingle(benchmark::State& state) {
  const Dataset& d = Load(static_cast<int>(state.range(0)));
  if (!Ready(state, d)) return;
  auto forest = *IsolationForest::Fit(d.fit, {.seed = 1});
  Eigen::Index i = 0;
  Eigen::VectorXd x(d.queries.cols());
  for (auto _ : state) {
    x = d.queries.row(i).transpose();
    benchmark::DoNotOptimize(forest->ScoreSample(x));
    i = (i + 1) % d.queries.rows();
  }
}

void BM_AutoencoderFit(benchmark::State& state) {
  const Dataset& d = Load(static_cast<int>(state.range(0)));
  if (!Ready(state, d)) return;
  AutoencoderOptions o;
  o.seed = 1;
  for (auto _ : state) benchmark::DoNotOptimize(Autoencoder::Fit(d.fit, o));
}

void BM_AutoencoderScoreSingle(benchmark::State& state) {
  const Dataset& d = Load(static_cast<int>(state.range(0)));
  if (!Ready(state, d)) return;
  AutoencoderOptions o;
  o.epochs = 2;
  auto ae = *Autoencoder::Fit(d.fit, o);
  Eigen::Index i = 0;
  Eigen::VectorXd x(d.queries.cols());
  for (auto _ : state) {
    x = d.queries.row(i).transpose();
    benchmark::DoNotOptimize(ae->ScoreSample(x));
    i = (i + 1) % d.queries.rows();
  }
}

// Feature extraction for one received message (comprehensive, 3 drones: 2 senders + own state).
void BM_FeatureExtractionPerMessage(benchmark::State& state) {
  auto extractor =
      FeatureExtractor::Create(*ConfigurationByName("comprehensive"), SwarmMessageSchema(), 2);
  FeatureTracker tracker(&*extractor);
  Frame frame;
  frame.own = Eigen::Vector4d(0, 0, 1, 0);
  frame.senders = {1, 2};
  frame.messages = {Eigen::Vector4d(-1.6, 1.1, 1, 0), Eigen::Vector4d(-1.6, -1.1, 1, 0)};
  tracker.Commit(frame, {true, true});
  frame.step = 1;
  int64_t messages = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(tracker.Extract(frame));
    messages += 2;
  }
  state.SetItemsProcessed(messages);
}

// The default detector's cost per received message: one track assessment and commit (the whole
// per-message work of the dynamics detector), on a sender flying a wandering velocity.
void BM_DynamicsPerMessage(benchmark::State& state) {
  std::mt19937_64 rng(1);
  std::normal_distribution<double> normal(0, 1);
  auto flight = [&](int steps) {
    LinkSequence s;
    s.sender = 1;
    Eigen::Vector2d p(0, 0), v(1, 0);
    for (int t = 0; t < steps; ++t) {
      // Two statements: the order of draws inside one argument list is unspecified.
      const double ax = normal(rng);
      const double ay = normal(rng);
      v = 0.95 * v + 0.1 * Eigen::Vector2d(ax, ay);
      p += 0.1 * v;
      Eigen::VectorXd m(4);
      m << p, v;
      s.steps.push_back(t);
      s.messages.push_back(m);
    }
    return s;
  };
  std::vector<LinkSequence> fit;
  for (int i = 0; i < 20; ++i) fit.push_back(flight(200));
  auto model = DynamicsModel::Fit(fit, {}, SwarmMessageSchema(), {});
  if (!model.ok()) {
    state.SkipWithError("dynamics fit failed");
    return;
  }
  const LinkSequence test = flight(100000);
  SenderTrack track;
  const Eigen::VectorXd no_own;
  size_t i = 0;
  for (auto _ : state) {
    if (i == test.messages.size()) {
      i = 0;
      track = SenderTrack();
    }
    const TrackAssessment a =
        track.Assess(**model, 1, static_cast<int64_t>(i), test.messages[i], no_own);
    track.Commit(**model, static_cast<int64_t>(i), test.messages[i], a, a.trusted);
    benchmark::DoNotOptimize(a.distance);
    ++i;
  }
  state.SetItemsProcessed(state.iterations());
}

#define DATASET_ARGS ->DenseRange(0, 3)
BENCHMARK(BM_LofFit) DATASET_ARGS->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_LofScoreSingle) DATASET_ARGS->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_LofScoreBatch1000) DATASET_ARGS->Unit(benchmark::kMillisecond);
BENCHMARK(BM_KdTreeKnnSingle) DATASET_ARGS->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_BruteForceKnnSingle) DATASET_ARGS->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_IsolationForestFit) DATASET_ARGS->Unit(benchmark::kMillisecond);
BENCHMARK(BM_IsolationForestScoreSingle) DATASET_ARGS->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_AutoencoderFit) DATASET_ARGS->Unit(benchmark::kMillisecond)->Iterations(1);
BENCHMARK(BM_AutoencoderScoreSingle) DATASET_ARGS->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_FeatureExtractionPerMessage)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_DynamicsPerMessage)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace tif

BENCHMARK_MAIN();
