// SPDX-License-Identifier: Apache-2.0
#include "mofeas/robot/robot_model.hpp"

#include <console_bridge/console.h>
#include <tinyxml.h>
#include <urdf_parser/urdf_parser.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <sstream>

#include "mofeas/common/error.hpp"

namespace fs = std::filesystem;

namespace mofeas::robot {
namespace {

// urdfdom reports parse problems through console_bridge; capture them so our exception can name the
// element instead of printing to stderr.
class CapturingHandler : public console_bridge::OutputHandler {
 public:
  void log(const std::string& text, console_bridge::LogLevel level, const char*, int) override {
    if (level >= console_bridge::CONSOLE_BRIDGE_LOG_WARN) messages.push_back(text);
  }
  std::vector<std::string> messages;
};

std::mutex& parser_mutex() {
  static std::mutex mutex;
  return mutex;
}

Eigen::Isometry3d to_isometry(const urdf::Pose& pose) {
  Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
  out.linear() = Eigen::Quaterniond(pose.rotation.w, pose.rotation.x, pose.rotation.y, pose.rotation.z)
                     .normalized()
                     .toRotationMatrix();
  out.translation() = Eigen::Vector3d(pose.position.x, pose.position.y, pose.position.z);
  return out;
}

std::string read_file(const std::string& path, const char* what) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw FileError(std::string(what) + " file not found: " + path);
  std::ifstream in(path);
  if (!in) throw FileError(std::string(what) + " file not readable: " + path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string resolve_mesh(const std::string& uri, const fs::path& urdf_dir, const RobotLoadOptions& options,
                         const std::string& urdf_path, const std::string& link_name) {
  const std::string package_prefix = "package://";
  const std::string file_prefix = "file://";
  fs::path resolved;
  if (uri.rfind(package_prefix, 0) == 0) {
    const std::string rest = uri.substr(package_prefix.size());
    const auto slash = rest.find('/');
    if (slash == std::string::npos)
      throw FileError(urdf_path + ": link '" + link_name + "' mesh '" + uri + "' has no path after the package");
    const std::string package = rest.substr(0, slash);
    const std::string relative = rest.substr(slash + 1);
    auto it = options.package_dirs.find(package);
    if (it != options.package_dirs.end()) {
      resolved = fs::path(it->second) / relative;
    } else {
      // Walk up from the URDF's directory to a folder named like the package.
      for (fs::path dir = urdf_dir; !dir.empty(); dir = dir.parent_path()) {
        if (dir.filename() == package) {
          resolved = dir / relative;
          break;
        }
        if (dir == dir.parent_path()) break;
      }
      if (resolved.empty())
        throw FileError(urdf_path + ": link '" + link_name + "' mesh '" + uri + "': package '" + package +
                        "' not found above the URDF and not in package_dirs");
    }
  } else if (uri.rfind(file_prefix, 0) == 0) {
    resolved = uri.substr(file_prefix.size());
  } else {
    resolved = fs::path(uri).is_absolute() ? fs::path(uri) : urdf_dir / uri;
  }
  std::error_code ec;
  if (!fs::exists(resolved, ec))
    throw FileError(urdf_path + ": link '" + link_name + "' mesh '" + uri + "' resolves to missing file " +
                    resolved.string());
  return fs::weakly_canonical(resolved, ec).string();
}

CollisionShape convert_collision(const urdf::Collision& collision, const fs::path& urdf_dir,
                                 const RobotLoadOptions& options, const std::string& urdf_path,
                                 const std::string& link_name) {
  CollisionShape shape;
  shape.origin = to_isometry(collision.origin);
  if (!collision.geometry)
    throw FileError(urdf_path + ": link '" + link_name + "' has a <collision> without <geometry>");
  switch (collision.geometry->type) {
    case urdf::Geometry::MESH: {
      const auto& mesh = static_cast<const urdf::Mesh&>(*collision.geometry);
      shape.type = CollisionShape::Type::kMesh;
      shape.mesh_path = resolve_mesh(mesh.filename, urdf_dir, options, urdf_path, link_name);
      shape.mesh_scale = Eigen::Vector3d(mesh.scale.x, mesh.scale.y, mesh.scale.z);
      break;
    }
    case urdf::Geometry::BOX: {
      const auto& box = static_cast<const urdf::Box&>(*collision.geometry);
      shape.type = CollisionShape::Type::kBox;
      shape.box_size = Eigen::Vector3d(box.dim.x, box.dim.y, box.dim.z);
      break;
    }
    case urdf::Geometry::SPHERE: {
      shape.type = CollisionShape::Type::kSphere;
      shape.radius = static_cast<const urdf::Sphere&>(*collision.geometry).radius;
      break;
    }
    case urdf::Geometry::CYLINDER: {
      const auto& cylinder = static_cast<const urdf::Cylinder&>(*collision.geometry);
      shape.type = CollisionShape::Type::kCylinder;
      shape.radius = cylinder.radius;
      shape.length = cylinder.length;
      break;
    }
  }
  return shape;
}

}  // namespace

RobotModel RobotModel::load(const std::string& urdf_path, const RobotLoadOptions& options) {
  const std::string xml = read_file(urdf_path, "URDF");
  {
    TiXmlDocument doc;
    doc.Parse(xml.c_str());
    if (doc.Error()) {
      std::ostringstream msg;
      msg << urdf_path << ": malformed XML at line " << doc.ErrorRow() << ", column " << doc.ErrorCol() << ": "
          << doc.ErrorDesc();
      throw FileError(msg.str());
    }
  }
  urdf::ModelInterfaceSharedPtr urdf_model;
  {
    std::lock_guard<std::mutex> lock(parser_mutex());
    CapturingHandler handler;
    console_bridge::useOutputHandler(&handler);
    urdf_model = urdf::parseURDF(xml);
    console_bridge::restorePreviousOutputHandler();
    if (!urdf_model) {
      std::string detail = handler.messages.empty() ? "invalid URDF" : handler.messages.front();
      for (size_t i = 1; i < handler.messages.size(); ++i) detail += "; " + handler.messages[i];
      throw FileError(urdf_path + ": " + detail);
    }
  }

  RobotModel model;
  model.name_ = urdf_model->getName();
  model.urdf_path_ = urdf_path;
  const fs::path urdf_dir = fs::absolute(fs::path(urdf_path)).parent_path();

  const std::string base = options.base_link.empty() ? urdf_model->getRoot()->name : options.base_link;
  if (!urdf_model->getLink(base)) throw FileError(urdf_path + ": unknown base link '" + base + "'");
  if (!urdf_model->getLink(options.tip_link))
    throw FileError(urdf_path + ": unknown tip link '" + options.tip_link + "'");

  // Path from tip up to base: the arm chain.
  std::vector<std::string> chain_names;
  for (auto link = urdf_model->getLink(options.tip_link); link; link = link->getParent()) {
    chain_names.push_back(link->name);
    if (link->name == base) break;
  }
  if (chain_names.back() != base)
    throw FileError(urdf_path + ": tip link '" + options.tip_link + "' is not below base link '" + base + "'");
  std::set<std::string> on_chain(chain_names.begin(), chain_names.end());

  // Breadth-first from base keeps parents before children.
  std::vector<urdf::LinkConstSharedPtr> queue{urdf_model->getLink(base)};
  for (size_t head = 0; head < queue.size(); ++head) {
    const auto& ulink = queue[head];
    Link link;
    link.name = ulink->name;
    if (head > 0) {
      const auto& joint = ulink->parent_joint;
      link.parent = model.link_lookup_.at(joint->parent_link_name);
      link.joint_origin = to_isometry(joint->parent_to_joint_origin_transform);
      link.joint_name = joint->name;
      link.axis = Eigen::Vector3d(joint->axis.x, joint->axis.y, joint->axis.z);
      const bool chain_joint = on_chain.count(ulink->name) > 0;
      switch (joint->type) {
        case urdf::Joint::FIXED:
          link.joint_type = JointType::kFixed;
          break;
        case urdf::Joint::REVOLUTE:
        case urdf::Joint::CONTINUOUS: {
          if (!chain_joint)
            throw FileError(urdf_path + ": not a serial chain: revolute joint '" + joint->name + "' (child link '" +
                            ulink->name + "') branches off the chain to '" + options.tip_link + "'");
          if (link.axis.norm() < 1e-9) throw FileError(urdf_path + ": joint '" + joint->name + "' has a zero axis");
          link.axis.normalize();
          link.joint_type = JointType::kArm;
          link.joint_index = static_cast<int>(model.joint_names_.size());
          model.joint_names_.push_back(joint->name);
          double lower = -M_PI * 1e3, upper = M_PI * 1e3;
          if (joint->type == urdf::Joint::REVOLUTE) {
            if (!joint->limits) throw FileError(urdf_path + ": revolute joint '" + joint->name + "' has no <limit>");
            lower = joint->limits->lower;
            upper = joint->limits->upper;
            if (!(lower < upper))
              throw FileError(urdf_path + ": joint '" + joint->name + "' <limit> lower " + std::to_string(lower) +
                              " is not below upper " + std::to_string(upper));
          }
          model.lower_.conservativeResize(link.joint_index + 1);
          model.upper_.conservativeResize(link.joint_index + 1);
          model.lower_[link.joint_index] = lower;
          model.upper_[link.joint_index] = upper;
          break;
        }
        case urdf::Joint::PRISMATIC: {
          if (chain_joint)
            throw FileError(urdf_path + ": prismatic joint '" + joint->name +
                            "' on the arm chain is not supported (only as a gripper finger)");
          if (link.axis.norm() < 1e-9) throw FileError(urdf_path + ": joint '" + joint->name + "' has a zero axis");
          link.axis.normalize();
          link.joint_type = JointType::kFinger;
          if (joint->limits) {
            link.finger_lower = joint->limits->lower;
            link.finger_upper = joint->limits->upper;
          }
          break;
        }
        default:
          throw FileError(urdf_path + ": joint '" + joint->name + "' has an unsupported type (floating/planar)");
      }
    }
    for (const auto& collision : ulink->collision_array) {
      if (collision) link.collisions.push_back(convert_collision(*collision, urdf_dir, options, urdf_path, link.name));
    }
    model.link_lookup_[link.name] = static_cast<int>(model.links_.size());
    model.links_.push_back(std::move(link));
    for (const auto& child : ulink->child_links) queue.push_back(child);
  }
  for (auto it = chain_names.rbegin(); it != chain_names.rend(); ++it)
    model.chain_.push_back(model.link_lookup_.at(*it));
  model.tip_index_ = model.link_lookup_.at(options.tip_link);
  if (model.joint_names_.empty()) throw FileError(urdf_path + ": no revolute joints between base and tip");

  double finger_travel = 0.0;
  for (const auto& link : model.links_)
    if (link.joint_type == JointType::kFinger) finger_travel += link.finger_upper - link.finger_lower;
  model.max_opening_ = finger_travel;
  model.home_ = 0.5 * (model.lower_ + model.upper_);

  if (!options.srdf_path.empty()) {
    const std::string srdf_xml = read_file(options.srdf_path, "SRDF");
    TiXmlDocument doc;
    doc.Parse(srdf_xml.c_str());
    if (doc.Error()) {
      std::ostringstream msg;
      msg << options.srdf_path << ": malformed XML at line " << doc.ErrorRow() << ", column " << doc.ErrorCol() << ": "
          << doc.ErrorDesc();
      throw FileError(msg.str());
    }
    const TiXmlElement* robot = doc.FirstChildElement("robot");
    if (!robot) throw FileError(options.srdf_path + ": no <robot> element");
    for (auto* pair = robot->FirstChildElement("disable_collisions"); pair;
         pair = pair->NextSiblingElement("disable_collisions")) {
      const char* a = pair->Attribute("link1");
      const char* b = pair->Attribute("link2");
      if (!a || !b) throw FileError(options.srdf_path + ": <disable_collisions> needs link1 and link2");
      auto ia = model.link_lookup_.find(a), ib = model.link_lookup_.find(b);
      if (ia == model.link_lookup_.end() || ib == model.link_lookup_.end())
        throw FileError(options.srdf_path + ": <disable_collisions> names unknown link '" +
                        std::string(ia == model.link_lookup_.end() ? a : b) + "'");
      model.allowed_pairs_.insert(std::minmax(ia->second, ib->second));
    }
    for (auto* state = robot->FirstChildElement("group_state"); state;
         state = state->NextSiblingElement("group_state")) {
      const char* state_name = state->Attribute("name");
      if (!state_name || std::string(state_name) != "default") continue;
      for (auto* joint = state->FirstChildElement("joint"); joint; joint = joint->NextSiblingElement("joint")) {
        const char* joint_name = joint->Attribute("name");
        double value = 0.0;
        if (!joint_name || joint->QueryDoubleAttribute("value", &value) != TIXML_SUCCESS)
          throw FileError(options.srdf_path + ": <group_state name=\"default\"> has a <joint> without name/value");
        for (int i = 0; i < model.dof(); ++i)
          if (model.joint_names_[i] == joint_name) model.home_[i] = value;
      }
    }
  }
  // Links joined directly (parent-child) never collide meaningfully with each other.
  for (size_t i = 0; i < model.links_.size(); ++i)
    if (model.links_[i].parent >= 0) model.allowed_pairs_.insert(std::minmax<int>(model.links_[i].parent, i));
  model.check_configuration(model.home_, 1e-9);
  return model;
}

int RobotModel::link_index(const std::string& name) const {
  auto it = link_lookup_.find(name);
  if (it == link_lookup_.end()) throw InvalidInput("robot '" + name_ + "' has no link named '" + name + "'");
  return it->second;
}

bool RobotModel::collision_allowed(int link_a, int link_b) const {
  return allowed_pairs_.count(std::minmax(link_a, link_b)) > 0;
}

bool RobotModel::within_limits(const Eigen::VectorXd& q, double tolerance) const {
  if (q.size() != dof()) return false;
  for (int i = 0; i < dof(); ++i)
    if (!std::isfinite(q[i]) || q[i] < lower_[i] - tolerance || q[i] > upper_[i] + tolerance) return false;
  return true;
}

void RobotModel::check_configuration(const Eigen::VectorXd& q, double tolerance) const {
  if (q.size() != dof())
    throw InvalidInput("configuration has " + std::to_string(q.size()) + " values, robot '" + name_ + "' has " +
                       std::to_string(dof()) + " joints");
  for (int i = 0; i < dof(); ++i) {
    if (!std::isfinite(q[i]))
      throw InvalidInput("configuration q[" + std::to_string(i) + "] (" + joint_names_[i] + ") is " +
                         std::to_string(q[i]));
    if (q[i] < lower_[i] - tolerance || q[i] > upper_[i] + tolerance) {
      std::ostringstream msg;
      msg << "configuration q[" << i << "] (" << joint_names_[i] << ") = " << q[i] << " is outside the limits ["
          << lower_[i] << ", " << upper_[i] << "]";
      throw InvalidInput(msg.str());
    }
  }
}

}  // namespace mofeas::robot
