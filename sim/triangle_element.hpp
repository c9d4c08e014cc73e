#pragma once
// The 3- and 6-node surface triangle (internal to sim/): shape functions and a quadrature
// rule, shared by cavity volumes and contact pressures.
#include <array>

namespace cavsim {

// 6-point rule on the reference triangle, exact for degree 4: enough for x·(x_ξ × x_η)
// and N_a (x_ξ × x_η) on quadratic triangles. Weights sum to 1/2.
struct TrianglePoint {
  double xi, eta, weight;
};
inline const std::array<TrianglePoint, 6>& triangle_rule() {
  static const std::array<TrianglePoint, 6> rule = [] {
    const double a1 = 0.445948490915965, w1 = 0.223381589678011 / 2;
    const double a2 = 0.091576213509771, w2 = 0.109951743655322 / 2;
    return std::array<TrianglePoint, 6>{{{a1, a1, w1}, {1 - 2 * a1, a1, w1}, {a1, 1 - 2 * a1, w1},
                                         {a2, a2, w2}, {1 - 2 * a2, a2, w2}, {a2, 1 - 2 * a2, w2}}};
  }();
  return rule;
}

// Triangle shape functions (values and ξ/η derivatives) for 3 or 6 nodes, node order as
// in SurfacePatch: corners, then mid-edges (0-1), (1-2), (2-0).
inline void triangle_shape(int nodes, double xi, double eta, double* n, double* dxi, double* deta) {
  const double l[3] = {1 - xi - eta, xi, eta};
  const double dl_xi[3] = {-1, 1, 0}, dl_eta[3] = {-1, 0, 1};
  if (nodes == 3) {
    for (int a = 0; a < 3; ++a) n[a] = l[a], dxi[a] = dl_xi[a], deta[a] = dl_eta[a];
    return;
  }
  for (int a = 0; a < 3; ++a) {
    n[a] = l[a] * (2 * l[a] - 1);
    dxi[a] = (4 * l[a] - 1) * dl_xi[a];
    deta[a] = (4 * l[a] - 1) * dl_eta[a];
    const int b = (a + 1) % 3;
    n[3 + a] = 4 * l[a] * l[b];
    dxi[3 + a] = 4 * (dl_xi[a] * l[b] + l[a] * dl_xi[b]);
    deta[3 + a] = 4 * (dl_eta[a] * l[b] + l[a] * dl_eta[b]);
  }
}

}  // namespace cavsim
