#include "sim/neural_network.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <cstring>
#include <random>

#include "layouts/errors.hpp"

namespace cavsim {

NeuralNetwork::NeuralNetwork(const std::vector<int>& sizes, unsigned seed) {
  std::mt19937 random(seed);
  for (size_t l = 0; l + 1 < sizes.size(); ++l) {
    const double limit = std::sqrt(6.0 / (sizes[l] + sizes[l + 1]));
    std::uniform_real_distribution<double> uniform(-limit, limit);
    Eigen::MatrixXd w(sizes[l + 1], sizes[l]);
    for (int k = 0; k < w.size(); ++k) w.data()[k] = uniform(random);
    weights_.push_back(w);
    biases_.push_back(Eigen::VectorXd::Zero(sizes[l + 1]));
  }
}

Eigen::VectorXd NeuralNetwork::parameters() const {
  std::vector<double> p;
  for (size_t l = 0; l < weights_.size(); ++l) {
    p.insert(p.end(), weights_[l].data(), weights_[l].data() + weights_[l].size());
    p.insert(p.end(), biases_[l].data(), biases_[l].data() + biases_[l].size());
  }
  return Eigen::Map<Eigen::VectorXd>(p.data(), p.size());
}

void NeuralNetwork::set_parameters(const Eigen::VectorXd& p) {
  int at = 0;
  for (size_t l = 0; l < weights_.size(); ++l) {
    std::copy_n(p.data() + at, weights_[l].size(), weights_[l].data());
    at += static_cast<int>(weights_[l].size());
    std::copy_n(p.data() + at, biases_[l].size(), biases_[l].data());
    at += static_cast<int>(biases_[l].size());
  }
}

double NeuralNetwork::loss(const Eigen::MatrixXd& x, const Eigen::MatrixXd& y, Eigen::VectorXd* gradient) const {
  // Samples as columns internally: activations a_l (size_l × n).
  const int layers = static_cast<int>(weights_.size()), n = static_cast<int>(x.rows());
  std::vector<Eigen::MatrixXd> a(layers + 1);
  a[0] = x.transpose();
  for (int l = 0; l < layers; ++l) {
    Eigen::MatrixXd z = weights_[l] * a[l];
    z.colwise() += biases_[l];
    a[l + 1] = l + 1 < layers ? Eigen::MatrixXd(z.array().tanh()) : z;
  }
  const Eigen::MatrixXd error = a[layers] - y.transpose();
  const double value = error.squaredNorm() / n;
  if (!gradient) return value;
  std::vector<Eigen::MatrixXd> grad_w(layers);
  std::vector<Eigen::VectorXd> grad_b(layers);
  Eigen::MatrixXd delta = 2.0 / n * error;  // dL/dz of the output layer
  for (int l = layers - 1; l >= 0; --l) {
    grad_w[l] = delta * a[l].transpose();
    grad_b[l] = delta.rowwise().sum();
    if (l > 0) delta = (weights_[l].transpose() * delta).array() * (1 - a[l].array().square());
  }
  std::vector<double> g;
  for (int l = 0; l < layers; ++l) {
    g.insert(g.end(), grad_w[l].data(), grad_w[l].data() + grad_w[l].size());
    g.insert(g.end(), grad_b[l].data(), grad_b[l].data() + grad_b[l].size());
  }
  *gradient = Eigen::Map<Eigen::VectorXd>(g.data(), g.size());
  return value;
}

NeuralNetwork NeuralNetwork::train(const Eigen::MatrixXd& inputs, const Eigen::MatrixXd& targets, const NetworkSettings& s) {
  const int n = static_cast<int>(inputs.rows());
  if (n < 2 || targets.rows() != n) throw InputError("network: needs at least two training samples with one target row each");
  if (!inputs.allFinite() || !targets.allFinite()) throw InputError("network: training data must be finite");
  std::vector<int> sizes{static_cast<int>(inputs.cols())};
  sizes.insert(sizes.end(), s.hidden.begin(), s.hidden.end());
  sizes.push_back(static_cast<int>(targets.cols()));
  NeuralNetwork net(sizes, s.seed);
  const auto standardise = [](const Eigen::MatrixXd& m, Eigen::VectorXd& mean, Eigen::VectorXd& scale) {
    mean = m.colwise().mean().transpose();
    scale = ((m.rowwise() - mean.transpose()).colwise().squaredNorm() / m.rows()).cwiseSqrt().transpose();
    for (int k = 0; k < scale.size(); ++k)
      if (!(scale[k] > 0)) scale[k] = 1;
    return Eigen::MatrixXd((m.rowwise() - mean.transpose()).array().rowwise() / scale.transpose().array());
  };
  const Eigen::MatrixXd x = standardise(inputs, net.in_mean_, net.in_scale_);
  const Eigen::MatrixXd y = standardise(targets, net.out_mean_, net.out_scale_);
  // The mini-batch products are small (128 x 32): Eigen's OpenMP split of each gains
  // nothing, and when another process shares the cores every product waits at its
  // barrier. Measured on the CLI test's network (461 presses): 5.4 s alone with one
  // thread or two, but 5.6 s against over 150 s beside a niced two-process job.
  struct SerialEigen {
    SerialEigen() { Eigen::setNbThreads(1); }
    ~SerialEigen() { Eigen::setNbThreads(0); }  // 0: follow OpenMP again (cavsim sets no other count)
  } serial;
  // Adam (Kingma & Ba 2015) with the usual constants.
  Eigen::VectorXd p = net.parameters(), m = Eigen::VectorXd::Zero(p.size()), v = Eigen::VectorXd::Zero(p.size()), g;
  const double beta1 = 0.9, beta2 = 0.999, eps = 1e-8;
  std::mt19937 random(s.seed + 1);
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  long step = 0;
  const int batch = std::clamp(s.batch, 1, n);
  for (int epoch = 0; epoch < s.epochs; ++epoch) {
    std::shuffle(order.begin(), order.end(), random);
    for (int start = 0; start < n; start += batch) {
      const int count = std::min(batch, n - start);
      Eigen::MatrixXd bx(count, x.cols()), by(count, y.cols());
      for (int k = 0; k < count; ++k) bx.row(k) = x.row(order[start + k]), by.row(k) = y.row(order[start + k]);
      net.set_parameters(p);
      net.loss(bx, by, &g);
      ++step;
      m = beta1 * m + (1 - beta1) * g;
      v = beta2 * v + (1 - beta2) * g.cwiseProduct(g);
      const double correction = std::sqrt(1 - std::pow(beta2, step)) / (1 - std::pow(beta1, step));
      p -= s.learning_rate * correction * (m.array() / (v.array().sqrt() + eps)).matrix();
    }
  }
  net.set_parameters(p);
  return net;
}

Eigen::VectorXd NeuralNetwork::predict(const Eigen::VectorXd& input) const {
  Eigen::VectorXd a = (input - in_mean_).cwiseQuotient(in_scale_);
  for (size_t l = 0; l < weights_.size(); ++l) {
    const Eigen::VectorXd z = weights_[l] * a + biases_[l];
    a = l + 1 < weights_.size() ? Eigen::VectorXd(z.array().tanh()) : z;
  }
  return a.cwiseProduct(out_scale_) + out_mean_;
}

namespace {
constexpr char kNetworkMagic[8] = {'c', 'v', 's', 'n', 'e', 't', '0', '1'};

void put(std::string& out, const double* values, size_t count) { out.append(reinterpret_cast<const char*>(values), count * sizeof(double)); }
bool take(const std::string& in, size_t& at, double* values, size_t count) {
  if (in.size() < at + count * sizeof(double)) return false;
  std::memcpy(values, in.data() + at, count * sizeof(double));
  at += count * sizeof(double);
  return true;
}
}  // namespace

std::string NeuralNetwork::serialize() const {
  std::string out(kNetworkMagic, sizeof kNetworkMagic);
  // Sizes stored as doubles (exact for any layer width) to keep one record type.
  std::vector<double> sizes{static_cast<double>(weights_.size())};
  for (const Eigen::MatrixXd& w : weights_) sizes.push_back(w.cols());
  if (!weights_.empty()) sizes.push_back(weights_.back().rows());
  put(out, sizes.data(), sizes.size());
  for (size_t l = 0; l < weights_.size(); ++l) {
    put(out, weights_[l].data(), weights_[l].size());
    put(out, biases_[l].data(), biases_[l].size());
  }
  for (const Eigen::VectorXd* v : {&in_mean_, &in_scale_, &out_mean_, &out_scale_}) put(out, v->data(), v->size());
  return out;
}

bool NeuralNetwork::deserialize(const std::string& bytes, NeuralNetwork& network) {
  if (bytes.compare(0, sizeof kNetworkMagic, kNetworkMagic, sizeof kNetworkMagic) != 0) return false;
  size_t at = sizeof kNetworkMagic;
  double layers = 0;
  if (!take(bytes, at, &layers, 1) || !(layers >= 1 && layers <= 16)) return false;
  std::vector<double> sizes(static_cast<size_t>(layers) + 1);
  if (!take(bytes, at, sizes.data(), sizes.size())) return false;
  for (double size : sizes)
    if (!(size >= 1 && size <= 1e5)) return false;
  NeuralNetwork net;
  for (size_t l = 0; l + 1 < sizes.size(); ++l) {
    net.weights_.emplace_back(static_cast<int>(sizes[l + 1]), static_cast<int>(sizes[l]));
    net.biases_.emplace_back(static_cast<int>(sizes[l + 1]));
    if (!take(bytes, at, net.weights_.back().data(), net.weights_.back().size()) || !take(bytes, at, net.biases_.back().data(), net.biases_.back().size()))
      return false;
  }
  const int inputs = static_cast<int>(sizes.front()), outputs = static_cast<int>(sizes.back());
  net.in_mean_.resize(inputs), net.in_scale_.resize(inputs), net.out_mean_.resize(outputs), net.out_scale_.resize(outputs);
  for (Eigen::VectorXd* v : {&net.in_mean_, &net.in_scale_, &net.out_mean_, &net.out_scale_})
    if (!take(bytes, at, v->data(), v->size())) return false;
  if (at != bytes.size()) return false;
  network = std::move(net);
  return true;
}

}  // namespace cavsim
