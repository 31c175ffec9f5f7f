// Grouped bar charts as standalone SVG, for the evaluation report's figures (the style of the
// paper's Figures 1 and 2: one group per category, one bar per series, a legend). Written here
// rather than with a plotting library so the report needs nothing beyond this binary.
#ifndef TIF_CLIENT_PLOTS_H_
#define TIF_CLIENT_PLOTS_H_

#include <string>
#include <vector>

namespace tif::client {

struct BarSeries {
  std::string name;
  std::vector<double> values;  // one per category
};

struct BarChart {
  std::string title;
  std::string y_label;
  std::vector<std::string> categories;
  std::vector<BarSeries> series;
};

// The chart as an SVG document. Negative values hang below a zero line; the value axis has
// round ticks covering every value and zero.
std::string RenderSvg(const BarChart& chart);

}  // namespace tif::client

#endif  // TIF_CLIENT_PLOTS_H_
