#pragma once
// The paper's learned baseline (Sec. IV-A): a feed-forward network, cavity volumes -> 128
// -> 40 -> (x, y, F), trained on squared error by back-propagation. A small dense
// implementation: tanh hidden layers, linear output, inputs and outputs standardised,
// Adam on shuffled mini-batches, every random draw from one seed (reproducible).
#include <Eigen/Core>
#include <string>
#include <vector>

namespace cavsim {

struct NetworkSettings {
  std::vector<int> hidden{128, 40};
  int epochs = 2000;
  int batch = 32;
  double learning_rate = 1e-3;
  unsigned seed = 1;
};

class NeuralNetwork {
 public:
  // inputs: n × d_in, targets: n × d_out (one sample per row).
  static NeuralNetwork train(const Eigen::MatrixXd& inputs, const Eigen::MatrixXd& targets, const NetworkSettings& settings);

  Eigen::VectorXd predict(const Eigen::VectorXd& input) const;

  // Binary form (layer sizes, weights, biases and the standardisation, bit-exact) for a cache.
  std::string serialize() const;
  // Returns false when `bytes` is not a network of this format.
  static bool deserialize(const std::string& bytes, NeuralNetwork& network);

  // Mean squared error over standardised samples (rows), and its gradient with respect to
  // every parameter in the order of parameters() (for training and the derivative test).
  double loss(const Eigen::MatrixXd& standard_inputs, const Eigen::MatrixXd& standard_targets, Eigen::VectorXd* gradient) const;
  Eigen::VectorXd parameters() const;
  void set_parameters(const Eigen::VectorXd& p);

  // An untrained network with given layer sizes and seeded Glorot-uniform weights.
  NeuralNetwork(const std::vector<int>& sizes, unsigned seed);
  NeuralNetwork() = default;

 private:
  std::vector<Eigen::MatrixXd> weights_;  // layer l: sizes[l+1] × sizes[l]
  std::vector<Eigen::VectorXd> biases_;
  Eigen::VectorXd in_mean_, in_scale_, out_mean_, out_scale_;
};

}  // namespace cavsim
