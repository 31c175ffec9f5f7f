// tif-detect: the TIF detectors on your own feature vectors (CSV rows, no header).
//
//   tif-detect fit --kind lof --input baseline.csv --out model.tifd [--contamination 0.05]
//       [--n_neighbors 20] [--seed 0] [--sklearn_exact] [--standardize] [--holdout 0.2]
//   tif-detect score --model model.tifd --input queries.csv      # prints score,trust,decision
//
// With --sklearn_exact and without --standardize, LOF is scikit-learn's
// LocalOutlierFactor(novelty=True) on the raw rows: same scores, offset_ and predict.
#include <cstdio>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_format.h"
#include "common/csv.h"
#include "common/file_io.h"
#include "models/trust_model.h"

ABSL_FLAG(std::string, kind, "lof", "fit: lof, iforest or autoencoder");
ABSL_FLAG(std::string, input, "", "CSV of feature vectors, one per row, no header");
ABSL_FLAG(std::string, out, "", "fit: where to write the model");
ABSL_FLAG(std::string, model, "", "score: a model written by fit");
ABSL_FLAG(double, contamination, 0.05, "fit: expected share of outliers, (0, 0.5]");
ABSL_FLAG(int, n_neighbors, 20, "fit: LOF neighbourhood size");
ABSL_FLAG(uint64_t, seed, 0, "fit: seed of the isolation forest / autoencoder");
ABSL_FLAG(bool, sklearn_exact, false, "fit: LOF exactly as scikit-learn (no distance floor)");
ABSL_FLAG(bool, standardize, false, "fit: standardise features on the fit rows first");
ABSL_FLAG(double, holdout, 0.0,
          "fit: share of the last rows held out to calibrate the threshold (0: training offset)");

namespace tif {
namespace {

int Fail(const absl::Status& status) {
  std::fprintf(stderr, "tif-detect: %s\n", std::string(status.ToString()).c_str());
  return 1;
}

int Fit() {
  if (absl::GetFlag(FLAGS_input).empty() || absl::GetFlag(FLAGS_out).empty()) {
    return Fail(absl::InvalidArgumentError("fit needs --input and --out"));
  }
  auto kind = DetectorKindByName(absl::GetFlag(FLAGS_kind));
  if (!kind.ok()) return Fail(kind.status());
  auto rows = ReadCsvMatrix(absl::GetFlag(FLAGS_input));
  if (!rows.ok()) return Fail(rows.status());
  const double holdout = absl::GetFlag(FLAGS_holdout);
  if (!(holdout >= 0 && holdout < 1)) {
    return Fail(absl::InvalidArgumentError(
        absl::StrFormat("--holdout is %g, expected [0, 1)", holdout)));
  }
  const Eigen::Index held = static_cast<Eigen::Index>(holdout * rows->rows());
  DetectorSpec spec;
  spec.kind = *kind;
  spec.contamination = absl::GetFlag(FLAGS_contamination);
  spec.n_neighbors = absl::GetFlag(FLAGS_n_neighbors);
  spec.seed = absl::GetFlag(FLAGS_seed);
  spec.sklearn_exact = absl::GetFlag(FLAGS_sklearn_exact);
  spec.standardize = absl::GetFlag(FLAGS_standardize);
  auto model = TrustModel::Fit(rows->topRows(rows->rows() - held), rows->bottomRows(held), spec);
  if (!model.ok()) return Fail(model.status());
  if (auto s = WriteFileAtomically(absl::GetFlag(FLAGS_out), (*model)->ToBytes()); !s.ok()) {
    return Fail(s);
  }
  std::fprintf(stderr,
               "tif-detect: fitted %s on %lld x %lld (calibration rows %lld), threshold %.17g, "
               "wrote %s\n",
               DetectorKindName(*kind).c_str(), static_cast<long long>(rows->rows() - held),
               static_cast<long long>(rows->cols()), static_cast<long long>(held),
               (*model)->threshold(), absl::GetFlag(FLAGS_out).c_str());
  return 0;
}

int Score() {
  if (absl::GetFlag(FLAGS_input).empty() || absl::GetFlag(FLAGS_model).empty()) {
    return Fail(absl::InvalidArgumentError("score needs --model and --input"));
  }
  auto bytes = ReadFile(absl::GetFlag(FLAGS_model));
  if (!bytes.ok()) return Fail(bytes.status());
  auto model = TrustModel::FromBytes(*bytes);
  if (!model.ok()) return Fail(model.status());
  auto rows = ReadCsvMatrix(absl::GetFlag(FLAGS_input));
  if (!rows.ok()) return Fail(rows.status());
  if (rows->rows() > 0 && rows->cols() != (*model)->dimension()) {
    return Fail(absl::InvalidArgumentError(
        absl::StrFormat("%s has %d values per row, the model expects %d",
                        absl::GetFlag(FLAGS_input), rows->cols(), (*model)->dimension())));
  }
  std::string out = "score,trust,decision\n";
  Eigen::VectorXd x((*model)->dimension());
  for (Eigen::Index r = 0; r < rows->rows(); ++r) {
    x = rows->row(r).transpose();
    const TrustDecision d = (*model)->Decide(x);
    absl::StrAppendFormat(&out, "%.17g,%.6f,%s\n", d.score, d.trust,
                          d.trusted ? "trusted" : "untrusted");
  }
  std::fputs(out.c_str(), stdout);
  return 0;
}

}  // namespace
}  // namespace tif

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "tif-detect fit|score [flags]\n"
      "  fit    fits a detector on --input rows and writes --out\n"
      "  score  prints score,trust,decision for every --input row under --model");
  std::vector<char*> args = absl::ParseCommandLine(argc, argv);
  if (args.size() != 2) {
    std::fprintf(stderr, "tif-detect: expected one command, fit or score (see --help)\n");
    return 2;
  }
  const std::string command = args[1];
  if (command == "fit") return tif::Fit();
  if (command == "score") return tif::Score();
  std::fprintf(stderr, "tif-detect: unknown command '%s', expected fit or score\n",
               command.c_str());
  return 2;
}
