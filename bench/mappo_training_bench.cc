// Training throughput of the MAPPO trainer: one PPO update (5 episodes of 200 steps, 10 epochs)
// per iteration, reported as environment steps per second, with 1 and 2 worker threads.
//   build/bin/mappo_training_bench --benchmark_repetitions=3
#include "benchmark/benchmark.h"
#include "sim/mappo_trainer.h"

namespace tif::sim {
namespace {

void BM_MappoUpdate(benchmark::State& state) {
  MappoOptions options;
  options.threads = static_cast<int>(state.range(0));
  options.total_steps = 1'000'000'000;  // never reached; keeps the learning rate schedule flat
  auto trainer = MappoTrainer::Create(SwarmConfig{}, options);
  if (!trainer.ok()) {
    state.SkipWithError(std::string(trainer.status().message()).c_str());
    return;
  }
  int64_t steps = 0;
  for (auto _ : state) {
    auto progress = (*trainer)->RunUpdates(1);
    if (!progress.ok()) {
      state.SkipWithError(std::string(progress.status().message()).c_str());
      return;
    }
    steps += options.episodes_per_update * 200;
  }
  state.counters["env_steps_per_s"] =
      benchmark::Counter(static_cast<double>(steps), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_MappoUpdate)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->MinTime(5.0)->UseRealTime();

// The policy's inference cost: one deterministic action for one drone.
void BM_PolicyAct(benchmark::State& state) {
  auto trainer = MappoTrainer::Create(SwarmConfig{}, MappoOptions{});
  const MappoPolicy policy = (*trainer)->Policy();
  const Eigen::VectorXd obs = Eigen::VectorXd::LinSpaced(ObservationSize(3), -1, 1);
  for (auto _ : state) benchmark::DoNotOptimize(policy.Act(0, obs));
}
BENCHMARK(BM_PolicyAct);

}  // namespace
}  // namespace tif::sim

BENCHMARK_MAIN();
