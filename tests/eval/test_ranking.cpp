// Ranking of generated grasps against closed forms: the pose distance's half-turn symmetry, the
// contact agreement exp(-(d+² + d-²) / 2σ²), widths from points between the fingers, and the
// collision filter on points placed inside the gripper's boxes.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>

#include "core/error.hpp"
#include "core/rng.hpp"
#include "eval/ranking.hpp"
#include "support/errors.hpp"

namespace hgf {
namespace {

Eigen::Matrix4d pose(const Eigen::Matrix3d& R, const Eigen::Vector3d& t) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = R;
  T.topRightCorner<3, 1>() = t;
  return T;
}

Eigen::Matrix3d rz(double a) {
  return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()).toRotationMatrix();
}

Eigen::Matrix4d random_pose(Rng& rng) {
  const Eigen::Quaterniond q(rng.normal(), rng.normal(), rng.normal(), rng.normal());
  return pose(
      q.normalized().toRotationMatrix(),
      Eigen::Vector3d(rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(0.3, 0.7)));
}

// Points of G's frame mapped into the camera.
Eigen::Vector3d in_cam(const Eigen::Matrix4d& G, double x, double y, double z) {
  return (G * Eigen::Vector4d(x, y, z, 1)).head<3>();
}

TEST(Ranking, DistanceIsSymmetricUnderTheFingerSwap) {
  Rng rng(3, 0);
  for (int k = 0; k < 20; ++k) {
    const auto G = random_pose(rng);
    Eigen::Matrix4d H = G;
    H.topLeftCorner<3, 3>() = G.topLeftCorner<3, 3>() * rz(std::numbers::pi);
    EXPECT_NEAR(eval::grasp_distance(G, H), 0.0, 1e-7);
    const double a = rng.uniform(0.01, 1.5);
    H.topLeftCorner<3, 3>() = G.topLeftCorner<3, 3>() * rz(a);
    H.topRightCorner<3, 1>() += Eigen::Vector3d(0.03, 0, 0.04);  // |Δp| = 0.05
    // Closed form: a rotation a < π/2 about z is nearer than the swapped π − a.
    EXPECT_NEAR(eval::grasp_distance(G, H), a + 0.05, 1e-9);
    EXPECT_NEAR(eval::grasp_distance(H, G), a + 0.05, 1e-9);
  }
}

TEST(Ranking, DensityRanksTheClusterAboveTheOutlier) {
  Rng rng(5, 0);
  const auto G0 = random_pose(rng);
  std::vector<Eigen::Matrix4d> gs;
  for (int k = 0; k < 15; ++k) {
    Eigen::Matrix4d G = G0;
    G.topLeftCorner<3, 3>() = G0.topLeftCorner<3, 3>() * rz(rng.uniform(-0.05, 0.05));
    G.topRightCorner<3, 1>() += Eigen::Vector3d(rng.uniform(-0.005, 0.005), 0, 0);
    gs.push_back(G);
  }
  gs.push_back(pose(G0.topLeftCorner<3, 3>() *
                        Eigen::AngleAxisd(1.2, Eigen::Vector3d::UnitX()).toRotationMatrix(),
                    G0.topRightCorner<3, 1>() + Eigen::Vector3d(0.1, 0, 0)));
  // Contacts on both jaws of G0 so the contact term is ~1 everywhere in the cluster.
  const std::vector<Eigen::Vector3d> contacts = {in_cam(G0, 0.02, 0, 0), in_cam(G0, -0.02, 0, 0)};
  const auto r = eval::rank_grasps(gs, contacts, {}, false, labels::default_gripper());
  double best = 0;
  for (size_t k = 0; k < 15; ++k) {
    EXPECT_GT(r.scores[k].density, 5 * r.scores[15].density) << k;
    best = std::max(best, r.scores[k].density);
  }
  EXPECT_DOUBLE_EQ(best, 1.0);
  EXPECT_EQ(r.order.back(), 15);  // the outlier is ranked last
  ASSERT_EQ(r.order.size(), gs.size());
  for (size_t k = 1; k < r.order.size(); ++k)
    EXPECT_GE(r.scores[static_cast<size_t>(r.order[k - 1])].score,
              r.scores[static_cast<size_t>(r.order[k])].score);
}

TEST(Ranking, ContactAgreementMatchesTheClosedForm) {
  Rng rng(7, 0);
  const auto G = random_pose(rng);
  const auto g = labels::default_gripper();
  eval::RankOptions o;
  auto contact = [&](const std::vector<Eigen::Vector3d>& c) {
    return eval::rank_grasps({G}, c, {}, false, g, o).scores[0].contact;
  };
  // On the closing segment: distance 0 on both sides.
  EXPECT_NEAR(contact({in_cam(G, 0.03, 0, 0), in_cam(G, -0.01, 0, 0)}), 1.0, 1e-12);
  // Off the segment by dy = 1 cm on one side, dz = 2 cm on the other; the nearest counts.
  const double dp = 0.01, dm = 0.02, s = o.contact_sigma;
  EXPECT_NEAR(contact({in_cam(G, 0.02, dp, 0), in_cam(G, 0.02, 0.05, 0), in_cam(G, -0.02, 0, dm)}),
              std::exp(-(dp * dp + dm * dm) / (2 * s * s)), 1e-12);
  // Beyond the fingers' reach along x: the excess counts.
  const double ex = 0.01;
  EXPECT_NEAR(contact({in_cam(G, g.max_opening / 2 + ex, 0, 0), in_cam(G, -0.01, 0, 0)}),
              std::exp(-(ex * ex) / (2 * s * s)), 1e-12);
  // One side without contacts: no two-sided grasp.
  EXPECT_EQ(contact({in_cam(G, 0.02, 0, 0), in_cam(G, 0.03, 0, 0)}), 0.0);
  EXPECT_EQ(contact({}), 0.0);
}

TEST(Ranking, WidthComesFromThePointsBetweenTheFingers) {
  Rng rng(9, 0);
  const auto G = random_pose(rng);
  const auto g = labels::default_gripper();
  const std::vector<Eigen::Vector3d> contacts = {in_cam(G, 0.02, 0, 0), in_cam(G, -0.02, 0, 0)};
  // A 4 cm wide slab between the fingers (x in [-0.02, 0.02]).
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i <= 20; ++i)
    for (int j = -2; j <= 2; ++j) pts.push_back(in_cam(G, -0.02 + 0.002 * i, 0.002 * j, -0.005));
  auto r = eval::rank_grasps({G}, contacts, pts, true, g);
  EXPECT_NEAR(r.scores[0].width, 0.04 + 2 * g.collision_margin, 1e-9);
  EXPECT_EQ(r.scores[0].width_source, "depth");
  EXPECT_EQ(r.scores[0].collision_points, 0);
  EXPECT_FALSE(r.scores[0].colliding);
  ASSERT_EQ(r.order.size(), 1u);
  // Wider than the opening: flagged and dropped.
  pts.push_back(in_cam(G, 0.04, 0, -0.005));  // 8 cm + 2 margins > 8.5 cm
  pts.push_back(in_cam(G, -0.04, 0, -0.005));
  r = eval::rank_grasps({G}, contacts, pts, true, g);
  EXPECT_TRUE(r.scores[0].too_wide);
  EXPECT_DOUBLE_EQ(r.scores[0].width, g.max_opening);
  EXPECT_TRUE(r.order.empty());
  // Nothing between the fingers / no depth at all: fully open, and said so.
  r = eval::rank_grasps({G}, contacts, {in_cam(G, 0, 0, 0.2)}, true, g);
  EXPECT_DOUBLE_EQ(r.scores[0].width, g.max_opening);
  EXPECT_EQ(r.scores[0].width_source, "max_opening: no depth points between the fingers");
  r = eval::rank_grasps({G}, contacts, {}, false, g);
  EXPECT_EQ(r.scores[0].width_source, "max_opening: no depth");
  EXPECT_EQ(r.scores[0].collision_points, -1);
}

TEST(Ranking, PointsInsideTheGripperMarkACollision) {
  Rng rng(11, 0);
  const auto G = random_pose(rng);
  const auto g = labels::default_gripper();
  const std::vector<Eigen::Vector3d> contacts = {in_cam(G, 0.02, 0, 0), in_cam(G, -0.02, 0, 0)};
  eval::RankOptions o;
  // A patch of points in the middle of the palm box (z below the fingers' base).
  const double zp = g.finger_tip_depth - g.finger_length - g.palm_size.z() / 2;
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < o.max_collision_points + 2; ++i) pts.push_back(in_cam(G, 0.001 * i, 0, zp));
  auto r = eval::rank_grasps({G, G}, contacts, pts, true, g, o);
  EXPECT_EQ(r.scores[0].collision_points, o.max_collision_points + 2);
  EXPECT_TRUE(r.scores[0].colliding);
  EXPECT_TRUE(r.order.empty());
  // Within the noise tolerance: kept.
  pts.resize(static_cast<size_t>(o.max_collision_points));
  r = eval::rank_grasps({G}, contacts, pts, true, g, o);
  EXPECT_FALSE(r.scores[0].colliding);
  EXPECT_EQ(r.order.size(), 1u);
  // keep_infeasible keeps the colliding one, ranked after the feasible one.
  pts.resize(static_cast<size_t>(o.max_collision_points + 2), in_cam(G, 0, 0, zp));
  Eigen::Matrix4d far = G;
  far(0, 3) += 1.0;  // away from the points
  o.keep_infeasible = true;
  r = eval::rank_grasps({G, far}, contacts, pts, true, g, o);
  ASSERT_EQ(r.order.size(), 2u);
  EXPECT_EQ(r.order[0], 1);
  EXPECT_TRUE(r.scores[0].colliding);
  // top_k.
  o.top_k = 1;
  r = eval::rank_grasps({G, far}, contacts, pts, true, g, o);
  EXPECT_EQ(r.order.size(), 1u);
}

// Widths and collisions against the definition, brute force over every observed point of a
// cluttered scene: each grasp's nearby points are found through a grid of the points, which
// must not lose any point that is between the fingers or inside a gripper box.
TEST(Ranking, WidthsAndCollisionsEqualABruteForceOverEveryPoint) {
  Rng rng(21, 0);
  const auto g = labels::default_gripper();
  std::vector<Eigen::Matrix4d> grasps;
  for (int i = 0; i < 60; ++i) grasps.push_back(random_pose(rng));
  // Points around the grasps, densest near them; some far away (a wide scene).
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 6000; ++i) {
    const auto& G = grasps[static_cast<size_t>(rng.integer(60))];
    pts.push_back(in_cam(G, 0.06 * rng.normal(), 0.04 * rng.normal(), 0.05 * rng.normal()));
  }
  for (int i = 0; i < 500; ++i)
    pts.emplace_back(rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(0.2, 6));
  const std::vector<Eigen::Vector3d> contacts = {Eigen::Vector3d(0, 0, 0.5)};
  const double half = g.max_opening / 2;
  // Boxes at the planned width or opened fully, grown or not: inside a box by its definition
  // (the box's own frame, half extents + inflation), over every point of the scene.
  std::vector<int> collisions;
  for (bool full : {false, true})
    for (double inflation : {0.0, 0.005}) {
      eval::RankOptions o;
      o.collision_at_max_opening = full;
      o.box_inflation = inflation;
      const auto r = eval::rank_grasps(grasps, contacts, pts, true, g, o);
      int collided = 0, measured = 0, points = 0;
      for (size_t i = 0; i < grasps.size(); ++i) {
        const Eigen::Matrix3d Rt = grasps[i].topLeftCorner<3, 3>().transpose();
        const Eigen::Vector3d t = grasps[i].topRightCorner<3, 1>();
        std::vector<Eigen::Vector3d> local;
        double xmax = -1;
        for (const auto& p : pts) {
          const Eigen::Vector3d q = Rt * (p - t);
          local.push_back(q);
          if (std::abs(q.x()) <= half + g.finger_thickness &&
              std::abs(q.y()) <= g.finger_width / 2 &&
              q.z() >= g.finger_tip_depth - g.finger_length && q.z() <= g.finger_tip_depth)
            xmax = std::max(xmax, std::abs(q.x()));
        }
        const double width =
            xmax < 0 ? g.max_opening : std::min(2 * xmax + 2 * g.collision_margin, g.max_opening);
        int inside = 0;
        for (const auto& b : g.boxes(full ? g.max_opening : width))
          for (const auto& q : local) {
            const Eigen::Vector3d u = b.pose.inverse() * q;
            inside += std::abs(u.x()) <= b.size.x() / 2 + inflation &&
                      std::abs(u.y()) <= b.size.y() / 2 + inflation &&
                      std::abs(u.z()) <= b.size.z() / 2 + inflation;
          }
        const auto& s = r.scores[i];
        EXPECT_DOUBLE_EQ(s.width, width) << "grasp " << i;
        EXPECT_EQ(s.collision_points, inside)
            << "grasp " << i << " full " << full << " inflation " << inflation;
        EXPECT_EQ(s.colliding, inside > o.max_collision_points) << "grasp " << i;
        collided += s.collision_points > 0;
        measured += xmax >= 0;
        points += s.collision_points;
      }
      // The scene exercises both: grasps with points between the fingers and inside the boxes.
      EXPECT_GT(collided, 10);
      EXPECT_GT(measured, 10);
      collisions.push_back(points);
    }
  // The options change the check: grown boxes hold more points.
  EXPECT_NE(collisions[0], collisions[2]);
  EXPECT_GT(collisions[1], collisions[0]);
  EXPECT_GT(collisions[3], collisions[2]);
}

// Contact obstacles against the definition, brute force: a grasp's count is the contact
// vertices inside its boxes (opened fully without depth; with depth as the depth check opens
// them), grown by the inflation, in each box's own frame; more than the tolerated number
// demotes the grasp behind every clear one, never drops it; the scores and the depth check are
// untouched; off (or with no collision check) nothing is counted.
TEST(Ranking, ContactObstaclesDemoteGraspsWhoseBoxesHoldContactVerticesByBruteForce) {
  Rng rng(27, 0);
  const auto g = labels::default_gripper();
  std::vector<Eigen::Matrix4d> grasps;
  for (int i = 0; i < 60; ++i) grasps.push_back(random_pose(rng));
  // Around each grasp 0–7 contact vertices near where its fingers are when opened fully, and
  // depth points of a narrow object between its fingers (every second grasp: a planned width).
  std::vector<Eigen::Vector3d> contacts, pts;
  const double z_mid = g.finger_tip_depth - g.finger_length / 2;
  for (size_t i = 0; i < grasps.size(); ++i) {
    for (size_t k = 0; k < i % 8; ++k) {
      const double side = rng.uniform(0, 1) < 0.5 ? -1 : 1;
      contacts.push_back(in_cam(grasps[i], side * (g.max_opening / 2 + 0.004 * rng.normal()),
                                0.005 * rng.normal(), z_mid + 0.01 * rng.normal()));
    }
    if (i % 2 == 0)
      for (int k = 0; k < 20; ++k)
        pts.push_back(in_cam(grasps[i], 0.012 * rng.normal(), 0.003 * rng.normal(),
                             z_mid + 0.005 * rng.normal()));
  }
  auto inside = [&](const Eigen::Matrix4d& G, double width, double inflation) {
    const Eigen::Matrix4d Gi = G.inverse();
    int n = 0;
    for (const auto& b : g.boxes(width))
      for (const auto& c : contacts) {
        const Eigen::Vector3d u = b.pose.inverse() * (Gi * c.homogeneous()).head<3>();
        n += std::abs(u.x()) <= b.size.x() / 2 + inflation &&
             std::abs(u.y()) <= b.size.y() / 2 + inflation &&
             std::abs(u.z()) <= b.size.z() / 2 + inflation;
      }
    return n;
  };
  for (bool depth : {false, true})
    for (bool full : {false, true})
      for (double inflation : {0.0, 0.004})
        for (int tolerated : {0, 3}) {
          SCOPED_TRACE(std::to_string(depth) + std::to_string(full) + " " +
                       std::to_string(inflation) + " " + std::to_string(tolerated));
          eval::RankOptions o;
          o.contact_obstacles = true;
          o.collision_at_max_opening = full;
          o.box_inflation = inflation;
          o.max_collision_points = tolerated;
          o.keep_infeasible = true;  // every grasp in the order: the tiers are visible
          eval::RankOptions off = o;
          off.contact_obstacles = false;
          const auto r = eval::rank_grasps(grasps, contacts, pts, depth, g, o);
          const auto r_off = eval::rank_grasps(grasps, contacts, pts, depth, g, off);
          int demoted = 0, narrow = 0;
          for (size_t i = 0; i < grasps.size(); ++i) {
            const auto& s = r.scores[i];
            narrow += s.width < g.max_opening;
            const double width = !depth || full ? g.max_opening : s.width;
            EXPECT_EQ(s.contact_points, inside(grasps[i], width, inflation)) << "grasp " << i;
            EXPECT_EQ(s.contact_colliding, s.contact_points > tolerated) << "grasp " << i;
            demoted += s.contact_colliding;
            // The rest is what it is without them.
            const auto& t = r_off.scores[i];
            EXPECT_EQ(s.score, t.score);
            EXPECT_EQ(s.width, t.width);
            EXPECT_EQ(s.collision_points, t.collision_points);
            EXPECT_EQ(s.colliding, t.colliding);
            EXPECT_EQ(t.contact_points, -1);
            EXPECT_FALSE(t.contact_colliding);
          }
          EXPECT_GT(demoted, 5);
          EXPECT_LT(demoted, 55);
          if (depth) {  // planned widths: full and planned boxes differ
            EXPECT_GT(narrow, 5);
          }
          // Tiers: feasible and clear, feasible but contact-colliding, infeasible; each by
          // descending score; every grasp kept (keep_infeasible).
          ASSERT_EQ(r.order.size(), grasps.size());
          auto tier = [&](int i) {
            const auto& s = r.scores[static_cast<size_t>(i)];
            return s.colliding || s.too_wide ? 2 : s.contact_colliding ? 1 : 0;
          };
          for (size_t k = 1; k < r.order.size(); ++k) {
            const int a = r.order[k - 1], b = r.order[k];
            ASSERT_LE(tier(a), tier(b)) << k;
            if (tier(a) == tier(b)) {
              EXPECT_GE(r.scores[static_cast<size_t>(a)].score,
                        r.scores[static_cast<size_t>(b)].score);
            }
          }
          // top_k takes the head of the tiered order, demoted grasps filling what the clear
          // ones leave.
          for (int k : {3, static_cast<int>(grasps.size()) - demoted + 4}) {
            eval::RankOptions top = o;
            top.top_k = k;
            const auto head = eval::rank_grasps(grasps, contacts, pts, depth, g, top).order;
            EXPECT_EQ(head, std::vector<int>(r.order.begin(), r.order.begin() + k));
          }
          // Without keep_infeasible the depth check drops; the contacts never do.
          o.keep_infeasible = false;
          const auto kept = eval::rank_grasps(grasps, contacts, pts, depth, g, o);
          size_t feasible = 0;
          for (const auto& s : kept.scores) feasible += !(s.colliding || s.too_wide);
          EXPECT_EQ(kept.order.size(), feasible);
          if (!depth) {
            EXPECT_EQ(kept.order.size(), grasps.size());
          }
        }
  // No collision check: nothing counted.
  eval::RankOptions none;
  none.contact_obstacles = true;
  none.collision_check = false;
  for (const auto& s : eval::rank_grasps(grasps, contacts, {}, false, g, none).scores) {
    EXPECT_EQ(s.contact_points, -1);
    EXPECT_FALSE(s.contact_colliding);
  }
}

// score = density^p · contact: p = 0 ranks by the contact agreement alone (the closed form of
// ContactAgreementMatchesTheClosedForm), a large p by the density; and the options are checked.
TEST(Ranking, DensityPowerWeighsTheDensityAgainstTheContact) {
  Rng rng(9, 0);
  const auto g = labels::default_gripper();
  std::vector<Eigen::Matrix4d> grasps;
  for (int i = 0; i < 30; ++i) grasps.push_back(random_pose(rng));
  std::vector<Eigen::Vector3d> contacts;
  for (int i = 0; i < 40; ++i)
    contacts.push_back(in_cam(grasps[static_cast<size_t>(i % 30)], 0.05 * rng.normal(),
                              0.02 * rng.normal(), 0.02 * rng.normal()));
  eval::RankOptions o;
  o.contact_sigma = 0.05;
  const auto one = eval::rank_grasps(grasps, contacts, {}, false, g, o);
  for (double p : {0.0, 0.5, 2.0, 4.0}) {
    o.density_power = p;
    const auto r = eval::rank_grasps(grasps, contacts, {}, false, g, o);
    for (size_t i = 0; i < grasps.size(); ++i) {
      EXPECT_DOUBLE_EQ(r.scores[i].density, one.scores[i].density);
      EXPECT_DOUBLE_EQ(r.scores[i].contact, one.scores[i].contact);
      EXPECT_NEAR(r.scores[i].score, std::pow(one.scores[i].density, p) * one.scores[i].contact,
                  1e-12);
    }
    if (p == 0.0) {
      for (size_t k = 1; k < r.order.size(); ++k)
        EXPECT_GE(r.scores[static_cast<size_t>(r.order[k - 1])].contact,
                  r.scores[static_cast<size_t>(r.order[k])].contact);
    }
  }
  // The density computed once and passed in ranks the same.
  const auto d = eval::grasp_density(grasps);
  const auto again = eval::rank_grasps(grasps, d, contacts, {}, false, g, o);
  for (size_t i = 0; i < grasps.size(); ++i) EXPECT_DOUBLE_EQ(d[i], one.scores[i].density);
  EXPECT_EQ(again.order, eval::rank_grasps(grasps, contacts, {}, false, g, o).order);
  auto refused = [&](auto set, const char* field) {
    eval::RankOptions bad;
    set(bad);
    const auto e = test::error_of([&] { eval::rank_grasps(grasps, contacts, {}, false, g, bad); });
    EXPECT_NE(e.find(std::string("rank:") + field), std::string::npos) << e;
  };
  refused([](eval::RankOptions& b) { b.density_power = -1; }, "density_power");
  refused([](eval::RankOptions& b) { b.density_power = std::nan(""); }, "density_power");
  refused([](eval::RankOptions& b) { b.box_inflation = -0.001; }, "box_inflation");
  refused([](eval::RankOptions& b) { b.contact_threshold = 1.5; }, "contact_threshold");
  refused([](eval::RankOptions& b) { b.contact_sigma = 0; }, "contact_sigma");
  refused([](eval::RankOptions& b) { b.max_collision_points = -1; }, "max_collision_points");
  refused([](eval::RankOptions& b) { b.hand_clearance = 0.5; }, "hand_clearance");
  EXPECT_NE(test::error_of([&] {
              eval::rank_grasps(grasps, {0.5}, contacts, {}, false, g, o);
            }).find("one density per grasp"),
            std::string::npos);
}

TEST(Ranking, HandPointsAreThoseWithinTheClearanceOfAHandVertexByBruteForce) {
  Rng rng(23, 0);
  // A hand-sized cloud of vertices and depth points around and far from it (a wide scene, so
  // the grid's cells and its clamping at the bounds are both exercised).
  std::vector<Eigen::Vector3d> hand, pts;
  for (int i = 0; i < 778; ++i)
    hand.emplace_back(0.04 * rng.normal(), 0.03 * rng.normal(), 0.5 + 0.02 * rng.normal());
  for (int i = 0; i < 4000; ++i)
    pts.emplace_back(0.06 * rng.normal(), 0.05 * rng.normal(), 0.5 + 0.04 * rng.normal());
  for (int i = 0; i < 300; ++i)
    pts.emplace_back(rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(0.1, 4));
  pts.push_back(hand[7]);                                  // on a vertex: the hand's
  pts.push_back(hand[9] + Eigen::Vector3d(0.0099, 0, 0));  // just inside 1 cm
  pts.push_back(hand[9] + Eigen::Vector3d(0, 0.0101, 0));  // just outside, unless another is near
  for (double clearance : {1e-9, 0.003, 0.01, 0.025}) {
    std::vector<Eigen::Vector3d> expected;
    for (const auto& p : pts) {
      double d = 1e9;
      for (const auto& v : hand) d = std::min(d, (p - v).norm());
      if (d > clearance) expected.push_back(p);
    }
    const auto kept = eval::drop_hand_points(pts, hand, clearance);
    ASSERT_EQ(kept.size(), expected.size()) << "clearance " << clearance;
    for (size_t i = 0; i < kept.size(); ++i) EXPECT_EQ(kept[i], expected[i]) << i;  // order kept
    // The scene exercises both sides; a clearance of 1e-9 m (a grid far finer than the scene,
    // coarsened before it is sized) removes only the point placed on a vertex.
    if (clearance < 1e-6)
      EXPECT_EQ(pts.size() - kept.size(), 1u);
    else
      EXPECT_GT(pts.size() - kept.size(), 20u);
    EXPECT_GT(kept.size(), 300u);
  }
  EXPECT_EQ(eval::drop_hand_points(pts, hand, 0).size(), pts.size());  // 0: every point kept
  EXPECT_EQ(eval::drop_hand_points(pts, {}, 0.01).size(), pts.size());
  EXPECT_THROW(eval::drop_hand_points(pts, hand, std::nan("")), std::exception);
}

}  // namespace
}  // namespace hgf
