// Field-by-field exact comparison of two samples (bit-exact round trips and determinism).
#pragma once

#include <gtest/gtest.h>

#include "data/sample.hpp"

namespace hgf::data {

inline void expect_same_sample(const Sample& a, const Sample& b) {
  EXPECT_EQ(a.index, b.index);
  EXPECT_EQ(a.split, b.split);
  EXPECT_EQ(a.class_id, b.class_id);
  EXPECT_EQ(a.object_family, b.object_family);
  EXPECT_EQ(a.object_instance, b.object_instance);
  EXPECT_EQ(a.mirrored, b.mirrored);
  EXPECT_EQ(a.hand_pose, b.hand_pose);
  EXPECT_EQ(a.hand_shape, b.hand_shape);
  EXPECT_TRUE(a.T_cam_wrist == b.T_cam_wrist);
  EXPECT_TRUE(a.T_wrist_obj == b.T_wrist_obj);
  EXPECT_EQ(a.estimate.hand_pose, b.estimate.hand_pose);
  EXPECT_EQ(a.estimate.hand_shape, b.estimate.hand_shape);
  EXPECT_TRUE(a.estimate.T_cam_wrist == b.estimate.T_cam_wrist);
  EXPECT_EQ(a.hand_vertices, b.hand_vertices);
  EXPECT_EQ(a.contact, b.contact);
  EXPECT_EQ(a.penetration, b.penetration);
  ASSERT_EQ(a.T_wrist_grasp.size(), b.T_wrist_grasp.size());
  for (size_t g = 0; g < a.T_wrist_grasp.size(); ++g)
    EXPECT_TRUE(a.T_wrist_grasp[g] == b.T_wrist_grasp[g]);
  EXPECT_EQ(a.grasp_width, b.grasp_width);
  EXPECT_EQ(a.grasp_regions, b.grasp_regions);
  EXPECT_TRUE(a.K == b.K);
  EXPECT_EQ(a.image_size, b.image_size);
  EXPECT_EQ(a.crop_box, b.crop_box);
  EXPECT_EQ(a.rgb, b.rgb);
  EXPECT_EQ(a.depth, b.depth);
  EXPECT_EQ(a.mask, b.mask);
}

}  // namespace hgf::data
