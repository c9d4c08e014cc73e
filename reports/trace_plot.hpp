#pragma once
// A time-series plot as SVG: several curves against time, with a vertical marker.
#include <string>
#include <vector>

namespace cavsim {

struct Curve {
  std::string name;
  std::vector<double> values;  // one per time sample
};
// times_s and every curve have the same length (>= 2); marker_s < 0: no marker.
std::string time_series_svg(const std::string& title, const std::string& unit, const std::vector<double>& times_s, const std::vector<Curve>& curves,
                            double marker_s);

}  // namespace cavsim
