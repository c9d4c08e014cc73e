#include "reports/trace_plot.hpp"

#include <algorithm>
#include <cstdio>
#include <sstream>

#include "reports/output_files.hpp"

namespace cavsim {

std::string time_series_svg(const std::string& title, const std::string& unit, const std::vector<double>& t, const std::vector<Curve>& curves,
                            double marker_s) {
  static const char* palette[] = {"#d62728", "#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#17becf", "#7f7f7f"};
  const double w = 560, h = 260, left = 60, top = 30, plot_w = 400, plot_h = 190;
  double lo = 0, hi = 0;
  for (const Curve& c : curves)
    for (double v : c.values) lo = std::min(lo, v), hi = std::max(hi, v);
  if (!(hi > lo)) hi = lo + 1;
  const double t0 = t.front(), t1 = std::max(t.back(), t0 + 1e-9);
  const auto px = [&](double x) { return left + (x - t0) / (t1 - t0) * plot_w; };
  const auto py = [&](double y) { return top + (hi - y) / (hi - lo) * plot_h; };
  std::ostringstream svg;
  char num[64];
  svg << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << w << "\" height=\"" << h << "\" font-family=\"sans-serif\" font-size=\"11\">\n";
  svg << "<text x=\"" << left << "\" y=\"18\" font-size=\"13\">" << xml_escape(title) << "</text>\n";
  svg << "<rect x=\"" << left << "\" y=\"" << top << "\" width=\"" << plot_w << "\" height=\"" << plot_h << "\" fill=\"none\" stroke=\"#999\"/>\n";
  std::snprintf(num, sizeof num, "%.3g", hi);
  svg << "<text x=\"" << left - 4 << "\" y=\"" << top + 4 << "\" text-anchor=\"end\">" << num << "</text>\n";
  std::snprintf(num, sizeof num, "%.3g", lo);
  svg << "<text x=\"" << left - 4 << "\" y=\"" << top + plot_h << "\" text-anchor=\"end\">" << num << "</text>\n";
  svg << "<text x=\"" << left - 4 << "\" y=\"" << top + plot_h / 2 << "\" text-anchor=\"end\">" << xml_escape(unit) << "</text>\n";
  std::snprintf(num, sizeof num, "%.2f s", t0);
  svg << "<text x=\"" << left << "\" y=\"" << top + plot_h + 14 << "\">" << num << "</text>\n";
  std::snprintf(num, sizeof num, "%.2f s", t1);
  svg << "<text x=\"" << left + plot_w << "\" y=\"" << top + plot_h + 14 << "\" text-anchor=\"end\">" << num << "</text>\n";
  if (lo < 0 && hi > 0) svg << "<line x1=\"" << left << "\" x2=\"" << left + plot_w << "\" y1=\"" << py(0) << "\" y2=\"" << py(0) << "\" stroke=\"#ccc\"/>\n";
  if (marker_s >= t0 && marker_s <= t1)
    svg << "<line x1=\"" << px(marker_s) << "\" x2=\"" << px(marker_s) << "\" y1=\"" << top << "\" y2=\"" << top + plot_h << "\" stroke=\"#000\" stroke-dasharray=\"3 3\"/>\n";
  for (size_t c = 0; c < curves.size(); ++c) {
    svg << "<polyline fill=\"none\" stroke=\"" << palette[c % 8] << "\" stroke-width=\"1.2\" points=\"";
    // About 800 buckets are enough for the eye; each gives its lowest and highest sample,
    // in time order, so that a peak of one sample is drawn, and the last sample ends the line.
    const std::vector<double>& v = curves[c].values;
    const size_t stride = std::max<size_t>(1, t.size() / 800);
    size_t last = t.size();  // the last sample drawn
    const auto point = [&](size_t i) {
      std::snprintf(num, sizeof num, "%.1f,%.1f ", px(t[i]), py(v[i]));
      svg << num;
      last = i;
    };
    for (size_t begin = 0; begin < t.size(); begin += stride) {
      const size_t end = std::min(t.size(), begin + stride);
      const auto [low, high] = std::minmax_element(v.begin() + begin, v.begin() + end);
      const size_t first = std::min(low - v.begin(), high - v.begin()), second = std::max(low - v.begin(), high - v.begin());
      point(first);
      if (second != first) point(second);
    }
    if (last != t.size() - 1) point(t.size() - 1);
    svg << "\"/>\n<text x=\"" << left + plot_w + 10 << "\" y=\"" << top + 12 + 14 * c << "\" fill=\"" << palette[c % 8] << "\">" << xml_escape(curves[c].name) << "</text>\n";
  }
  svg << "</svg>\n";
  return svg.str();
}

}  // namespace cavsim
