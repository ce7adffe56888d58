// SPDX-License-Identifier: Apache-2.0
#include "mofeas/cascade/cascade.hpp"

#include <ATen/Parallel.h>
#include <torch/script.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <thread>

#include "mofeas/common/error.hpp"
#include "mofeas/geometry/farthest_point_sampling.hpp"
#include "mofeas/io/shard_io.hpp"
#include "mofeas/robot/assets.hpp"

namespace mofeas::cascade {

namespace {

constexpr const char* kExportFormat = "mofeas-graspfc-torchscript";
constexpr const char* kMetadataFile = "mofeas.json";
constexpr int kDescriptorVersion = 1;
// python/mofeas/models/export.py INPUT_SPEC (json.dumps, sort_keys); a test checks the two agree.
constexpr const char* kInputSpecJson =
    R"({"frame": "robot_base", "inputs": [{"dtype": "float32", "name": "points", "shape": ["N", 3], "units": "m"}, )"
    R"({"dtype": "int64", "name": "segmentation", "shape": ["N"], "values": {"0": "table", "1": "target", "2": )"
    R"("distractor"}}, {"dtype": "float32", "layout": "graspnet17", "name": "grasps", "shape": ["B", 17]}], )"
    R"("outputs": [{"dtype": "float32", "name": "logits", "shape": ["B"]}]})";
// Family -> the TorchScript class of the exported module's `model` submodule.
const std::map<std::string, std::string> kFamilyClass = {
    {"nnet", "GraspFCNNet"}, {"conv3d", "GraspFCConv3D"}, {"ptx", "GraspFCPTX"}};
/// The known families, for messages: "conv3d, nnet, ptx".
std::string family_list() {
  std::string out;
  for (const auto& [name, cls] : kFamilyClass) out += (out.empty() ? "" : ", ") + name;
  return out;
}
// clang-format off
constexpr const char* kGraspFields[17] = {"score", "width", "height", "depth",
                                          "R00", "R01", "R02", "R10", "R11", "R12", "R20", "R21", "R22",
                                          "tx", "ty", "tz", "object_id"};
// clang-format on

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

std::string first_line(const std::string& text) {
  const auto nl = text.find('\n');
  return nl == std::string::npos ? text : text.substr(0, nl);
}

using Json = nlohmann::json;

std::string metadata_string(const Json& meta, const char* key) {
  const auto it = meta.find(key);
  return it != meta.end() && it->is_string() ? it->get<std::string>() : std::string();
}

// Farther than this from the robot base, a coordinate is a unit or frame mistake (and float32 features
// overflow): refused rather than scored.
constexpr float kMaxCoordinateM = 1000.0f;

void validate_scene(const ClassifierScene& scene) {
  const Eigen::Index n = scene.points.rows();
  if (n == 0)
    throw InvalidInput("cascade: the scene cloud is empty (0 points); the classifier needs the target's points");
  if (static_cast<Eigen::Index>(scene.segmentation.size()) != n)
    throw InvalidInput("cascade: segmentation has " + std::to_string(scene.segmentation.size()) +
                       " entries but the cloud has " + std::to_string(n) + " points");
  bool any_target = false;
  for (Eigen::Index i = 0; i < n; ++i) {
    if (!scene.points.row(i).allFinite())
      throw InvalidInput("cascade: scene point " + std::to_string(i) + " is not finite");
    if (scene.points.row(i).cwiseAbs().maxCoeff() > kMaxCoordinateM)
      throw InvalidInput("cascade: scene point " + std::to_string(i) + " lies more than " +
                         std::to_string(static_cast<int>(kMaxCoordinateM)) +
                         " m from the robot base (is the cloud in metres, in the base frame?)");
    const std::int64_t s = scene.segmentation[i];
    if (s < 0 || s > 2)
      throw InvalidInput("cascade: segmentation[" + std::to_string(i) + "] = " + std::to_string(s) +
                         "; expected 0 (table), 1 (target) or 2 (distractor)");
    any_target = any_target || s == 1;
  }
  if (!any_target) throw InvalidInput("cascade: the segmentation has no target points (label 1)");
}

void validate_grasps(const GraspRows& grasps) {
  if (grasps.rows() == 0) throw InvalidInput("cascade: no grasps to score (B = 0)");
  for (Eigen::Index i = 0; i < grasps.rows(); ++i) {
    for (int c = 0; c < 17; ++c)
      if (!std::isfinite(grasps(i, c)))
        throw InvalidInput("cascade: grasp " + std::to_string(i) + " field " + kGraspFields[c] + " is " +
                           (std::isnan(grasps(i, c)) ? "NaN" : "infinite"));
    for (int c = 13; c < 16; ++c)
      if (std::abs(grasps(i, c)) > kMaxCoordinateM)
        throw InvalidInput("cascade: grasp " + std::to_string(i) + " field " + kGraspFields[c] + " = " +
                           std::to_string(grasps(i, c)) + " lies more than " +
                           std::to_string(static_cast<int>(kMaxCoordinateM)) + " m from the robot base");
    Eigen::Matrix3f r;
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) r(a, b) = grasps(i, 4 + 3 * a + b);
    const float err = (r.transpose() * r - Eigen::Matrix3f::Identity()).cwiseAbs().maxCoeff();
    if (err > 1e-3f)
      throw InvalidInput("cascade: grasp " + std::to_string(i) +
                         " R (fields R00..R22) is not a rotation (|R^T R - I| = " + std::to_string(err) + ")");
  }
}

}  // namespace

std::string expected_input_spec_json() { return kInputSpecJson; }

std::string to_string(Mode mode) {
  switch (mode) {
    case Mode::kPrefilter:
      return "prefilter";
    case Mode::kRank:
      return "rank";
    case Mode::kBoth:
      return "both";
  }
  return "?";
}

Mode parse_mode(const std::string& name) {
  if (name == "prefilter") return Mode::kPrefilter;
  if (name == "rank") return Mode::kRank;
  if (name == "both") return Mode::kBoth;
  throw InvalidInput("cascade mode must be prefilter, rank or both, got '" + name + "'");
}

void CascadeSettings::validate() const {
  if (batch_size < 1 || batch_size > kMaxBatchSize)
    throw InvalidInput("CascadeSettings.batch_size = " + std::to_string(batch_size) + ": must be an integer in [1, " +
                       std::to_string(kMaxBatchSize) + "]");
  if (threshold && !std::isfinite(*threshold)) throw InvalidInput("CascadeSettings.threshold must be finite");
  if (!expected_family.empty() && kFamilyClass.count(expected_family) == 0)
    throw InvalidInput("CascadeSettings.expected_family must be " + family_list() + " or empty, got '" +
                       expected_family + "'");
  label.validate();
}

ClassifierScene ClassifierScene::from_scene_input(const labelling::SceneInput& scene, int object_id) {
  const Eigen::Index n = scene.points.rows();
  if (n > 0 && static_cast<Eigen::Index>(scene.object_ids.size()) != n)
    throw InvalidInput("cascade: the scene has " + std::to_string(n) + " points but " +
                       std::to_string(scene.object_ids.size()) +
                       " object ids; the classifier needs per-point object ids to find the target");
  ClassifierScene out;
  out.points.resize(n, 3);
  out.segmentation.resize(n);
  const Eigen::Matrix3d r = scene.base_pose.rotation();
  const Eigen::Vector3d t = scene.base_pose.translation();
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector3d p = r.transpose() * (scene.points.row(i).transpose() - t);
    out.points.row(i) = p.cast<float>().transpose();
    const int id = scene.object_ids[i];
    out.segmentation[i] = id < 0 ? 0 : (id == object_id ? 1 : 2);
  }
  return out;
}

GraspRows grasps_to_base(const std::vector<labelling::Grasp>& grasps, const Eigen::Isometry3d& base_pose) {
  GraspRows rows(static_cast<Eigen::Index>(grasps.size()), 17);
  const Eigen::Matrix3d rb = base_pose.rotation();
  const Eigen::Vector3d tb = base_pose.translation();
  for (std::size_t i = 0; i < grasps.size(); ++i) {
    const labelling::Grasp& g = grasps[i];
    const Eigen::Matrix3d r = rb.transpose() * g.rotation;
    const Eigen::Vector3d t = rb.transpose() * (g.translation - tb);
    float* row = rows.row(static_cast<Eigen::Index>(i)).data();
    row[0] = static_cast<float>(g.score);
    row[1] = static_cast<float>(g.width);
    row[2] = static_cast<float>(g.height);
    row[3] = static_cast<float>(g.depth);
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) row[4 + 3 * a + b] = static_cast<float>(r(a, b));
    for (int a = 0; a < 3; ++a) row[13 + a] = static_cast<float>(t[a]);
    row[16] = static_cast<float>(g.object_id);
  }
  return rows;
}

struct Cascade::Impl {
  torch::jit::Module module;
};

Cascade::Cascade(std::shared_ptr<const Impl> impl, std::shared_ptr<const ModelInfo> info, CascadeSettings settings,
                 std::shared_ptr<const collision::RobotGeometry> robot)
    : impl_(std::move(impl)), info_(std::move(info)), settings_(std::move(settings)), robot_(std::move(robot)) {}
Cascade::Cascade(Cascade&&) noexcept = default;
Cascade& Cascade::operator=(Cascade&&) noexcept = default;
namespace {

/// Checks every parameter and buffer of `module` against the export's `tensor_sha256` (name -> SHA-256 of
/// the tensor's contiguous bytes, as mofeas.models.export.tensor_digests computes it): a file whose weights
/// changed after export (a flipped bit, a patched tensor) is refused, naming the file and the tensor.
void verify_tensor_digests(const torch::jit::Module& module, const Json& meta, const std::string& path) {
  const auto recorded = meta.find("tensor_sha256");
  if (recorded == meta.end() || !recorded->is_object())
    throw FileError(path + ": metadata has no tensor digests ('tensor_sha256'); re-export the model with this mofeas");
  std::set<std::string> seen;
  auto check = [&](const std::string& name, const torch::Tensor& value) {
    const auto want = recorded->find(name);
    if (want == recorded->end() || !want->is_string())
      throw FileError(path + ": tensor '" + name + "' has no recorded digest; the file was changed after export");
    const torch::Tensor t = value.detach().to(torch::kCPU).contiguous();
    const std::string got = io::sha256_bytes(t.data_ptr(), t.nbytes());
    if (got != want->get<std::string>())
      throw FileError(path + ": tensor '" + name +
                      "' does not match its recorded digest: the weights changed after "
                      "export (corrupted or edited file)");
    seen.insert(name);
  };
  for (const auto& p : module.named_parameters(/*recurse=*/true)) check(p.name, p.value);
  for (const auto& b : module.named_buffers(/*recurse=*/true)) check(b.name, b.value);
  if (seen.size() != recorded->size())
    throw FileError(path + ": the metadata records " + std::to_string(recorded->size()) +
                    " tensor digests but the "
                    "module holds " +
                    std::to_string(seen.size()) + " tensors; the file was changed after export");
}

}  // namespace

Cascade::~Cascade() = default;

Cascade Cascade::load(const std::string& path, CascadeSettings settings,
                      std::shared_ptr<const collision::RobotGeometry> robot, const std::string& asset_dir) {
  settings.validate();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) throw FileError(path + ": no such exported model file");
  auto impl = std::make_shared<Impl>();
  torch::jit::ExtraFilesMap extra{{kMetadataFile, ""}};
  try {
    impl->module = torch::jit::load(path, torch::kCPU, extra);
  } catch (const std::exception& e) {
    throw FileError(path + ": not a mofeas exported model (not a readable TorchScript archive: " +
                    printable(first_line(e.what())) + ")");
  }
  impl->module.eval();
  const std::string& raw = extra[kMetadataFile];
  if (raw.empty())
    throw FileError(path + ": not a mofeas exported model (TorchScript file without " + kMetadataFile + " metadata)");
  Json meta;
  try {
    meta = Json::parse(raw);
  } catch (const Json::parse_error& e) {
    throw FileError(path + ": " + kMetadataFile + " metadata is not valid JSON (" + printable(e.what()) + ")");
  }
  if (!meta.is_object()) throw FileError(path + ": " + kMetadataFile + " is not a JSON object");
  auto info = std::make_shared<ModelInfo>();
  info->path = path;
  info->metadata_json = raw;
  const std::string format = metadata_string(meta, "format");
  if (format != kExportFormat)
    throw FileError(path + ": metadata format is '" + format + "', expected '" + kExportFormat + "'");
  const auto version = meta.find("descriptor_version");
  const bool has_version = version != meta.end() && version->is_number();
  if (!has_version || version->get<double>() != kDescriptorVersion)
    throw FileError(path + ": descriptor version " +
                    (has_version ? std::to_string(version->get<long>()) : std::string("(missing)")) +
                    " does not match this mofeas (" + std::to_string(kDescriptorVersion) + "); re-export the model");
  info->descriptor_version = kDescriptorVersion;
  const auto spec = meta.find("input_spec");
  if (spec == meta.end() || *spec != Json::parse(kInputSpecJson))
    throw FileError(path + ": input spec mismatch: the file's input_spec differs from this mofeas' " + kInputSpecJson);
  info->family = metadata_string(meta, "family");
  auto family = kFamilyClass.find(info->family);
  if (family == kFamilyClass.end())
    throw FileError(path + ": unknown model family '" + info->family + "' (expected " + family_list() + ")");
  if (!settings.expected_family.empty() && info->family != settings.expected_family)
    throw FileError(path + ": wrong model family: the file holds a '" + info->family + "' model, expected '" +
                    settings.expected_family + "'");
  // The metadata must describe the network inside: a file whose metadata was copied from another
  // family's export is refused.
  std::string model_class = "(none)";
  if (impl->module.hasattr("model")) {
    const auto type = impl->module.attr("model").toModule().type();
    if (type->name()) model_class = type->name()->name();
  }
  if (model_class != family->second)
    throw FileError(path + ": metadata says family '" + info->family + "' but the module holds a " + model_class +
                    " (expected " + family->second + ")");
  verify_tensor_digests(impl->module, meta, path);
  const auto threshold = meta.find("threshold");
  if (threshold == meta.end() || !threshold->is_number() || !std::isfinite(threshold->get<double>()))
    throw FileError(path + ": metadata field 'threshold' is missing or not a finite number");
  info->threshold = threshold->get<double>();
  info->canonicalization = metadata_string(meta, "canonicalization");
  info->training_data_hash = metadata_string(meta, "training_data_hash");
  info->torch_version = metadata_string(meta, "torch_version");
  info->mofeas_version = metadata_string(meta, "mofeas_version");
  info->amortized =
      impl->module.find_method("encode_scene").has_value() && impl->module.find_method("score_encoded").has_value();
  info->shared_sampling = info->amortized && impl->module.find_method("sample_points").has_value() &&
                          impl->module.find_method("encode_scene_indexed").has_value();
  if (info->shared_sampling && impl->module.hasattr("preprocessor")) {
    const auto pre = impl->module.attr("preprocessor").toModule();
    if (pre.hasattr("num_points") && pre.attr("num_points").isInt())
      info->sample_points = static_cast<int>(pre.attr("num_points").toInt());
  }
  if (!robot) {
    robot = collision::RobotGeometry::build(
        std::make_shared<const robot::RobotModel>(robot::load_panda(robot::panda_description_dir(asset_dir))));
  }
  return Cascade(std::move(impl), std::move(info), std::move(settings), std::move(robot));
}

double Cascade::threshold() const { return settings_.threshold ? *settings_.threshold : info_->threshold; }

void Cascade::set_torch_threads(int threads) {
  if (threads < 1) throw InvalidInput("set_torch_threads: threads must be >= 1, got " + std::to_string(threads));
  const int cap = 4 * static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  if (threads > cap)
    throw InvalidInput("set_torch_threads: threads = " + std::to_string(threads) + " is more than 4x this machine's " +
                       std::to_string(cap / 4) + " hardware threads");
  at::set_num_threads(threads);
}

namespace {

torch::Tensor points_tensor(const ClassifierScene& scene) {
  return torch::from_blob(const_cast<float*>(scene.points.data()), {scene.points.rows(), 3}, torch::kFloat32).clone();
}

// The module's sample_points, computed natively (index for index the same; tests/python/test_fps.py).
torch::Tensor native_sample(const ClassifierScene& scene, int k) {
  const auto idx = geometry::farthest_point_sample(scene.points.data(), scene.points.rows(), k);
  return torch::from_blob(const_cast<std::int64_t*>(idx.data()), {static_cast<std::int64_t>(idx.size())}, torch::kInt64)
      .clone();
}

}  // namespace

std::vector<float> Cascade::score(const ClassifierScene& scene, const GraspRows& grasps) const {
  return score_sampled(scene, grasps, nullptr);
}

std::vector<float> Cascade::score_sampled(const ClassifierScene& scene, const GraspRows& grasps,
                                          const void* sample) const {
  validate_scene(scene);
  validate_grasps(grasps);
  const std::int64_t n = scene.points.rows();
  const std::int64_t b = grasps.rows();
  c10::InferenceMode guard;
  torch::Tensor points = points_tensor(scene);
  torch::Tensor segmentation =
      torch::from_blob(const_cast<std::int64_t*>(scene.segmentation.data()), {n}, torch::kInt64).clone();
  torch::Tensor all = torch::from_blob(const_cast<float*>(grasps.data()), {b, 17}, torch::kFloat32);
  std::vector<float> out(static_cast<std::size_t>(b));
  torch::jit::Module& module = const_cast<torch::jit::Module&>(impl_->module);
  try {
    const bool amortized = settings_.amortize_scene && info_->amortized;
    std::optional<torch::Tensor> own_sample;
    // (validate_scene has refused empty and non-finite clouds)
    if (amortized && settings_.native_sampling && sample == nullptr && info_->shared_sampling &&
        info_->sample_points > 0) {
      own_sample = native_sample(scene, info_->sample_points);
      sample = &*own_sample;
    }
    c10::IValue encoded;
    if (amortized && sample != nullptr)
      encoded =
          module.get_method("encode_scene_indexed")({points, segmentation, *static_cast<const torch::Tensor*>(sample)});
    else if (amortized)
      encoded = module.get_method("encode_scene")({points, segmentation});
    for (std::int64_t start = 0; start < b; start += settings_.batch_size) {
      const std::int64_t stop = std::min<std::int64_t>(b, start + settings_.batch_size);
      torch::Tensor batch = all.slice(0, start, stop).clone();
      torch::Tensor logits = amortized ? module.get_method("score_encoded")({encoded, batch}).toTensor()
                                       : module.forward({points, segmentation, batch}).toTensor();
      logits = logits.to(torch::kFloat32).contiguous();
      if (logits.dim() != 1 || logits.size(0) != stop - start)
        throw Error("cascade: " + info_->path + " returned logits of the wrong shape");
      // A corrupted weight file or an input beyond what the model was exported for shows as NaN/inf.
      const float* lp = logits.data_ptr<float>();
      for (std::int64_t j = 0; j < stop - start; ++j)
        if (!std::isfinite(lp[j]))
          throw Error("cascade: " + info_->path + " returned a non-finite logit for grasp " +
                      std::to_string(start + j) + " (corrupted weights, or inputs outside what it was trained on)");
      std::copy(logits.data_ptr<float>(), logits.data_ptr<float>() + (stop - start), out.begin() + start);
    }
  } catch (const c10::Error& e) {
    // The module's own validation (messages start with "mofeas:") or a TorchScript runtime error.
    throw InvalidInput("cascade: " + info_->path + " rejected the inputs: " + first_line(e.what_without_backtrace()));
  }
  return out;
}

std::vector<float> Cascade::score_scene(const labelling::SceneInput& scene) const {
  // Name non-finite fields in the caller's (table) frame, before the base-frame mapping mixes them.
  for (std::size_t i = 0; i < scene.grasps.size(); ++i) {
    const labelling::Grasp& g = scene.grasps[i];
    double row[17] = {g.score, g.width, g.height, g.depth};
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) row[4 + 3 * a + b] = g.rotation(a, b);
    for (int a = 0; a < 3; ++a) row[13 + a] = g.translation[a];
    row[16] = g.object_id;
    for (int c = 0; c < 17; ++c)
      if (!std::isfinite(row[c]))
        throw InvalidInput("cascade: scene grasp " + std::to_string(i) + " field " + kGraspFields[c] + " is " +
                           (std::isnan(row[c]) ? "NaN" : "infinite"));
  }
  if (!scene.base_pose.matrix().allFinite()) throw InvalidInput("cascade: robot_base_pose is not finite");
  std::map<int, std::vector<std::size_t>> by_object;
  for (std::size_t i = 0; i < scene.grasps.size(); ++i) by_object[scene.grasps[i].object_id].push_back(i);
  std::vector<float> logits(scene.grasps.size(), 0.0f);
  // FPS depends on the points only: sample once, share across the target objects (same base-frame cloud).
  const bool share = settings_.amortize_scene && info_->shared_sampling && by_object.size() > 1;
  std::optional<torch::Tensor> sample;
  for (const auto& [object_id, indices] : by_object) {
    const ClassifierScene view = ClassifierScene::from_scene_input(scene, object_id);
    if (share && !sample && view.points.rows() > 0 && view.points.allFinite()) {
      if (settings_.native_sampling && info_->sample_points > 0) {
        sample = native_sample(view, info_->sample_points);
      } else {
        c10::InferenceMode guard;
        torch::jit::Module& module = const_cast<torch::jit::Module&>(impl_->module);
        try {
          sample = module.get_method("sample_points")({points_tensor(view)}).toTensor();
        } catch (const c10::Error& e) {
          throw InvalidInput("cascade: " + info_->path +
                             " rejected the inputs: " + first_line(e.what_without_backtrace()));
        }
      }
    }
    std::vector<labelling::Grasp> subset;
    subset.reserve(indices.size());
    for (std::size_t i : indices) subset.push_back(scene.grasps[i]);
    GraspRows rows = grasps_to_base(subset, scene.base_pose);
    std::vector<float> part;
    try {
      part = score_sampled(view, rows, sample ? &*sample : nullptr);
    } catch (const InvalidInput& e) {
      std::string what = e.what();
      throw InvalidInput(what + " (grasps of target object " + std::to_string(object_id) +
                         "; grasp numbers count within that object's grasps)");
    }
    for (std::size_t j = 0; j < indices.size(); ++j) logits[indices[j]] = part[j];
  }
  return logits;
}

std::vector<std::size_t> Cascade::candidate_order(const std::vector<float>& logits) const {
  const double tau = threshold();
  // (a NaN would also break the sort's strict weak ordering)
  for (std::size_t i = 0; i < logits.size(); ++i)
    if (std::isnan(logits[i])) throw InvalidInput("candidate_order: logit " + std::to_string(i) + " is NaN");
  std::vector<std::size_t> order;
  order.reserve(logits.size());
  for (std::size_t i = 0; i < logits.size(); ++i)
    if (settings_.mode == Mode::kRank || logits[i] >= tau) order.push_back(i);
  if (settings_.mode != Mode::kPrefilter)
    std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return logits[a] > logits[b]; });
  return order;
}

CascadeResult Cascade::find_feasible(const labelling::SceneInput& scene, int k, const std::vector<std::uint64_t>* seeds,
                                     const std::atomic<bool>* stop) const {
  const auto t0 = Clock::now();
  if (seeds && seeds->size() != scene.grasps.size())
    throw InvalidInput("find_feasible: " + std::to_string(seeds->size()) + " seeds for " +
                       std::to_string(scene.grasps.size()) + " grasps");
  CascadeResult result;
  result.stats.candidates = scene.grasps.size();
  if (scene.grasps.empty()) {
    result.stats.total_seconds = seconds_since(t0);
    return result;
  }
  const auto tc = Clock::now();
  result.logits = score_scene(scene);
  result.stats.classifier_seconds = seconds_since(tc);
  result.order = candidate_order(result.logits);
  result.stats.candidates_dropped = scene.grasps.size() - result.order.size();
  if (!result.order.empty()) {
    labelling::LabelSettings label_settings = settings_.label;
    label_settings.keep_trajectory = true;
    auto obstacles = labelling::build_obstacles(scene, label_settings);
    collision::CheckerSettings checker_settings;
    checker_settings.self_collision = label_settings.self_collision;
    labelling::CheckerValidity validity(robot_, obstacles, checker_settings);
    labelling::Labeller labeller(std::shared_ptr<const robot::RobotModel>(robot_, &robot_->model()), label_settings);
    for (std::size_t index : result.order) {
      const std::uint64_t seed = seeds ? (*seeds)[index] : labelling::grasp_seed(settings_.seed, "", "", index);
      const auto tp = Clock::now();
      PlannerCall call;
      call.grasp_index = index;
      call.logit = result.logits[index];
      call.label = labeller.label(scene.grasps[index], scene.base_pose, validity, seed, stop);
      result.stats.planner_seconds += seconds_since(tp);
      if (call.label.abandoned) {
        result.stopped = true;
        break;
      }
      result.calls.push_back(std::move(call));
      if (result.calls.back().label.feasible) {
        result.feasible.push_back(result.calls.size() - 1);
        if (k > 0 && static_cast<int>(result.feasible.size()) >= k) break;
      }
    }
  }
  result.stats.planner_calls = result.calls.size();
  result.stats.feasible_found = result.feasible.size();
  result.stats.total_seconds = seconds_since(t0);
  return result;
}

}  // namespace mofeas::cascade
