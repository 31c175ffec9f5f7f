#include "client/plots.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_replace.h"

namespace tif::client {
namespace {

constexpr double kWidth = 820, kHeight = 440;
constexpr double kLeft = 80, kRight = 190, kTop = 50, kBottom = 60;  // margins
// A colour-blind-safe palette (Okabe and Ito).
constexpr const char* kColours[] = {"#0072B2", "#E69F00", "#009E73", "#D55E00",
                                    "#CC79A7", "#56B4E9", "#F0E442", "#000000"};

std::string Escape(const std::string& text) {
  return absl::StrReplaceAll(text, {{"&", "&amp;"}, {"<", "&lt;"}, {">", "&gt;"}, {"\"", "&quot;"}});
}

// A tick step of 1, 2 or 5 times a power of ten giving about five intervals over `span`.
double TickStep(double span) {
  if (span <= 0) return 1;
  const double raw = span / 5;
  const double power = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 5.0}) {
    if (m * power >= raw) return m * power;
  }
  return 10 * power;
}

// The bars, a group per category, and the categories' labels; `y_of` maps a value to its height.
template <typename YOf>
void AppendBars(const BarChart& chart, const YOf& y_of, std::string& svg) {
  const size_t groups = std::max<size_t>(chart.categories.size(), 1);
  const size_t bars = std::max<size_t>(chart.series.size(), 1);
  const double plot_w = kWidth - kLeft - kRight, plot_h = kHeight - kTop - kBottom;
  const double group_w = plot_w / groups;
  const double bar_w = group_w * 0.8 / bars;
  for (size_t g = 0; g < chart.categories.size(); ++g) {
    const double x0 = kLeft + g * group_w + group_w * 0.1;
    for (size_t s = 0; s < chart.series.size(); ++s) {
      if (g >= chart.series[s].values.size() || !std::isfinite(chart.series[s].values[g])) continue;
      const double v = chart.series[s].values[g];
      const double top = y_of(std::max(v, 0.0)), bottom = y_of(std::min(v, 0.0));
      absl::StrAppendFormat(&svg,
                            "<rect x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" height=\"%.1f\" "
                            "fill=\"%s\"><title>%s, %s: %g</title></rect>\n",
                            x0 + s * bar_w, top, bar_w * 0.92, std::max(bottom - top, 0.5),
                            kColours[s % std::size(kColours)], Escape(chart.series[s].name),
                            Escape(chart.categories[g]), v);
    }
    absl::StrAppendFormat(&svg, "<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"middle\">%s</text>\n",
                          kLeft + (g + 0.5) * group_w, kTop + plot_h + 20,
                          Escape(chart.categories[g]));
  }
}

void AppendLegend(const BarChart& chart, std::string& svg) {
  const double plot_w = kWidth - kLeft - kRight;
  for (size_t s = 0; s < chart.series.size(); ++s) {
    const double y = kTop + 10 + s * 20;
    absl::StrAppendFormat(&svg,
                          "<rect x=\"%.1f\" y=\"%.1f\" width=\"14\" height=\"14\" fill=\"%s\"/>\n"
                          "<text x=\"%.1f\" y=\"%.1f\">%s</text>\n",
                          kLeft + plot_w + 16, y, kColours[s % std::size(kColours)],
                          kLeft + plot_w + 36, y + 12, Escape(chart.series[s].name));
  }
}

}  // namespace

std::string RenderSvg(const BarChart& chart) {
  double lo = 0, hi = 0;
  for (const auto& s : chart.series) {
    for (double v : s.values) {
      if (std::isfinite(v)) lo = std::min(lo, v), hi = std::max(hi, v);
    }
  }
  if (hi == lo) hi = lo + 1;
  const double step = TickStep(hi - lo);
  lo = std::floor(lo / step) * step;
  hi = std::ceil(hi / step) * step;
  const double plot_w = kWidth - kLeft - kRight, plot_h = kHeight - kTop - kBottom;
  auto y_of = [&](double v) { return kTop + plot_h * (hi - v) / (hi - lo); };

  std::string svg = absl::StrFormat(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%.0f\" height=\"%.0f\" "
      "viewBox=\"0 0 %.0f %.0f\" font-family=\"sans-serif\" font-size=\"12\">\n"
      "<rect width=\"100%%\" height=\"100%%\" fill=\"white\"/>\n"
      "<text x=\"%.0f\" y=\"28\" font-size=\"16\" text-anchor=\"middle\">%s</text>\n",
      kWidth, kHeight, kWidth, kHeight, kLeft + plot_w / 2, Escape(chart.title));
  // Value axis: grid lines and ticks.
  for (double v = lo; v <= hi + step / 2; v += step) {
    const double y = y_of(v);
    const double shown = std::abs(v) < step * 1e-9 ? 0.0 : v;
    absl::StrAppendFormat(&svg,
                          "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"#ddd\"/>\n"
                          "<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"end\">%g</text>\n",
                          kLeft, y, kLeft + plot_w, y, kLeft - 6, y + 4, shown);
  }
  absl::StrAppendFormat(&svg,
                        "<text transform=\"translate(22 %.1f) rotate(-90)\" "
                        "text-anchor=\"middle\">%s</text>\n",
                        kTop + plot_h / 2, Escape(chart.y_label));
  AppendBars(chart, y_of, svg);
  // The zero line and the frame.
  absl::StrAppendFormat(&svg,
                        "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"black\"/>\n"
                        "<rect x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" height=\"%.1f\" fill=\"none\" "
                        "stroke=\"#444\"/>\n",
                        kLeft, y_of(0), kLeft + plot_w, y_of(0), kLeft, kTop, plot_w, plot_h);
  AppendLegend(chart, svg);
  svg += "</svg>\n";
  return svg;
}

}  // namespace tif::client
