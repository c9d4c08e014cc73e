// The learned baseline: its gradient against finite differences of its loss, and that it
// learns a smooth map it has not seen the samples of.
#include <catch2/catch.hpp>
#include <random>

#include "sim/neural_network.hpp"

using namespace cavsim;

TEST_CASE("network loss gradient matches central differences") {
  const NeuralNetwork net({4, 7, 5, 3}, 11);
  std::mt19937 random(5);
  std::normal_distribution<double> gauss;
  Eigen::MatrixXd x(6, 4), y(6, 3);
  for (int k = 0; k < x.size(); ++k) x.data()[k] = gauss(random);
  for (int k = 0; k < y.size(); ++k) y.data()[k] = gauss(random);
  Eigen::VectorXd g;
  net.loss(x, y, &g);
  const Eigen::VectorXd p = net.parameters();
  NeuralNetwork probe = net;
  const double h = 1e-6;
  double worst = 0;
  for (int k = 0; k < p.size(); ++k) {
    Eigen::VectorXd plus = p, minus = p;
    plus[k] += h;
    minus[k] -= h;
    probe.set_parameters(plus);
    const double up = probe.loss(x, y, nullptr);
    probe.set_parameters(minus);
    const double down = probe.loss(x, y, nullptr);
    worst = std::max(worst, std::abs((up - down) / (2 * h) - g[k]));
  }
  CHECK(worst < 1e-7 * (1 + g.cwiseAbs().maxCoeff()));
}

TEST_CASE("network trained with a seed is reproducible and fits a smooth map") {
  // Target: a smooth nonlinear map R^4 -> R^3, evaluated on held-out points.
  const auto truth = [](const Eigen::Vector4d& v) { return Eigen::Vector3d(std::sin(v[0]) + v[1], v[2] * v[3], v[0] - 0.5 * v[3]); };
  std::mt19937 random(9);
  std::uniform_real_distribution<double> uniform(-1, 1);
  const auto sample = [&](int n, Eigen::MatrixXd& x, Eigen::MatrixXd& y) {
    x.resize(n, 4), y.resize(n, 3);
    for (int i = 0; i < n; ++i) {
      Eigen::Vector4d v;
      for (int k = 0; k < 4; ++k) v[k] = uniform(random);
      x.row(i) = v.transpose();
      y.row(i) = truth(v).transpose();
    }
  };
  Eigen::MatrixXd x, y, tx, ty;
  sample(400, x, y);
  sample(100, tx, ty);
  NetworkSettings settings;
  settings.hidden = {32, 16};
  settings.epochs = 300;
  const NeuralNetwork a = NeuralNetwork::train(x, y, settings), b = NeuralNetwork::train(x, y, settings);
  CHECK(a.parameters() == b.parameters());
  double sum = 0, spread = 0;
  for (int i = 0; i < tx.rows(); ++i) {
    sum += (a.predict(tx.row(i).transpose()) - ty.row(i).transpose()).squaredNorm();
    spread += (ty.row(i).transpose() - ty.colwise().mean().transpose()).squaredNorm();
  }
  CHECK(sum / spread < 0.01);  // under 1 % of the target variance unexplained

  // The cached form predicts bit for bit what the trained network does; damaged bytes are refused.
  const std::string bytes = a.serialize();
  NeuralNetwork restored;
  REQUIRE(NeuralNetwork::deserialize(bytes, restored));
  for (int i = 0; i < tx.rows(); ++i) CHECK(restored.predict(tx.row(i).transpose()) == a.predict(tx.row(i).transpose()));
  CHECK_FALSE(NeuralNetwork::deserialize(bytes.substr(0, bytes.size() - 8), restored));
  CHECK_FALSE(NeuralNetwork::deserialize("cvsnet01", restored));
  CHECK_FALSE(NeuralNetwork::deserialize(bytes + "x", restored));
}
