// Body model: the default model's structure (19 parts, 54 parameters, the
// DOF counts per joint), file round trip, scaling, and malformed files that
// must fail with the file and line in the message.
#include "tracker/body_model.h"

#include <gtest/gtest.h>

namespace conetrack::tracker {
namespace {

TEST(BodyModel, DefaultAdultHasThePapersStructure) {
  const BodyModel m = BodyModel::DefaultAdult();
  EXPECT_EQ(m.num_parts(), 19);
  EXPECT_EQ(m.num_joint_dofs(), 48);
  EXPECT_EQ(m.num_params(), 54);
  // 5 chains share the root: count the root's children plus the chains through the thorax.
  int root_children = 0;
  for (const auto& p : m.parts()) root_children += p.parent == 0;
  EXPECT_EQ(root_children, 3);  // abdomen and the two thighs; the arms and the head branch at the thorax
  auto dofs_of = [&](const char* name) { return m.parts()[m.PartIndex(name)].dofs.size(); };
  EXPECT_EQ(dofs_of("l_forearm"), 2u);
  EXPECT_EQ(dofs_of("r_forearm"), 2u);
  EXPECT_EQ(dofs_of("l_shin"), 1u);
  EXPECT_EQ(dofs_of("r_shin"), 1u);
  for (const char* three : {"abdomen", "thorax", "neck", "head", "l_clavicle", "r_upperarm", "l_hand", "r_thigh", "l_foot"})
    EXPECT_EQ(dofs_of(three), 3u) << three;
  for (const auto& p : m.parts()) {
    EXPECT_GT(p.cone.a, 0.0) << p.name;
    EXPECT_GT(p.cone.z2, p.cone.z1) << p.name;
    EXPECT_GT(1 + p.cone.k * p.cone.z2, 0.0) << p.name;
    EXPECT_EQ(m.MirrorPart(m.MirrorPart(m.PartIndex(p.name))), m.PartIndex(p.name));
  }
  EXPECT_EQ(m.parts()[m.MirrorPart(m.PartIndex("l_hand"))].name, "r_hand");
  // Left parts are at negative x (x is the subject's right).
  EXPECT_LT(m.parts()[m.PartIndex("l_thigh")].joint_in_world_zero.x(), 0.0);
  EXPECT_GT(m.parts()[m.PartIndex("r_thigh")].joint_in_world_zero.x(), 0.0);
}

TEST(BodyModel, TextRoundTrip) {
  const BodyModel m = BodyModel::DefaultAdult();
  const BodyModel r = BodyModel::Parse(m.ToText(), "roundtrip");
  ASSERT_EQ(r.num_parts(), m.num_parts());
  ASSERT_EQ(r.num_joint_dofs(), m.num_joint_dofs());
  for (int i = 0; i < m.num_parts(); ++i) {
    const Cone& a = m.parts()[i].cone;
    const Cone& b = r.parts()[i].cone;
    EXPECT_NEAR(a.a, b.a, 1e-9);
    EXPECT_NEAR(a.b, b.b, 1e-9);
    EXPECT_NEAR(a.k, b.k, 1e-9);
    EXPECT_NEAR(a.z2 - a.z1, b.z2 - b.z1, 1e-9);
    EXPECT_TRUE(a.part_from_cone.isApprox(b.part_from_cone, 1e-9));
    EXPECT_TRUE(m.parts()[i].joint_in_parent.isApprox(r.parts()[i].joint_in_parent, 1e-9) ||
                m.parts()[i].joint_in_parent.norm() < 1e-12);
  }
  for (int d = 0; d < m.num_joint_dofs(); ++d) {
    EXPECT_EQ(m.dofs()[d].name, r.dofs()[d].name);
    EXPECT_NEAR(m.dofs()[d].lower_rad, r.dofs()[d].lower_rad, 1e-9);
    EXPECT_EQ(m.dofs()[d].rest_prior_scale, r.dofs()[d].rest_prior_scale) << m.dofs()[d].name;
  }
}

// The optional `rest` factor of a dof line: default 1; the default model eases the hands' swings and the spine's
// bending (0.1); any other DOF keeps 1. ToText writes it only where it is not 1.
TEST(BodyModel, RestPriorScalesOfTheDofs) {
  const BodyModel m = BodyModel::DefaultAdult();
  for (const auto& d : m.dofs()) {
    const std::string& n = d.name;
    const bool hand_swing = n == "l_hand.flex" || n == "l_hand.dev" || n == "r_hand.flex" || n == "r_hand.dev";
    const bool spine_bend = n == "abdomen.flex" || n == "abdomen.side" || n == "thorax.flex" || n == "thorax.side";
    EXPECT_EQ(d.rest_prior_scale, hand_swing || spine_bend ? 0.1 : 1.0) << n;
  }
  const std::string text =
      "conetrack-body 1\npart pelvis - joint 0 0 1\ncone pelvis from 0 0 0 to 0 0 0.2 radii 0.1 0.1 scale 1 xaxis 1 0 0\n"
      "part a pelvis joint 0 0 0.8\ndof a flex x -10 10 rest 0.25\ndof a side y -10 10\n"
      "cone a from 0 0 0 to 0 0 -0.3 radii 0.05 0.05 scale 1 xaxis 1 0 0\n";
  const BodyModel a = BodyModel::Parse(text, "rest.body");
  EXPECT_EQ(a.dofs()[a.DofIndex("a.flex")].rest_prior_scale, 0.25);
  EXPECT_EQ(a.dofs()[a.DofIndex("a.side")].rest_prior_scale, 1.0);
  const std::string out = a.ToText();
  EXPECT_NE(out.find(" rest 0.25\n"), std::string::npos) << out;
  EXPECT_EQ(out.find(" rest 1"), std::string::npos) << out;
}

TEST(BodyModel, ScalesToHeight) {
  const BodyModel m = BodyModel::DefaultAdult();
  const BodyModel s = m.Scaled(1.925);  // 10 % taller
  EXPECT_NEAR(s.height_m(), 1.925, 1e-12);
  const int head = m.PartIndex("head");
  EXPECT_NEAR(s.parts()[head].joint_in_world_zero.z(), 1.1 * m.parts()[head].joint_in_world_zero.z(), 1e-12);
  EXPECT_NEAR(s.parts()[head].cone.a, 1.1 * m.parts()[head].cone.a, 1e-12);
  // The taper's end scale (1 + k L) is unchanged by a uniform scaling.
  const Cone& a = m.parts()[head].cone;
  const Cone& b = s.parts()[head].cone;
  EXPECT_NEAR(1 + a.k * a.z2, 1 + b.k * b.z2, 1e-12);
}

TEST(BodyModel, PartScaleMovesTheSubtree) {
  const BodyModel m = BodyModel::DefaultAdult();
  const int thigh = m.PartIndex("l_thigh"), shin = m.PartIndex("l_shin"), foot = m.PartIndex("l_foot");
  const BodyModel s = m.WithPartScale(thigh, 1.2, 1.1);
  const Eigen::Vector3d d0 = m.parts()[shin].joint_in_world_zero - m.parts()[thigh].joint_in_world_zero;
  const Eigen::Vector3d d1 = s.parts()[shin].joint_in_world_zero - s.parts()[thigh].joint_in_world_zero;
  EXPECT_TRUE(d1.isApprox(1.2 * d0, 1e-12));
  EXPECT_TRUE(s.parts()[foot].joint_in_parent.isApprox(m.parts()[foot].joint_in_parent, 1e-12));
  EXPECT_NEAR(s.parts()[thigh].cone.a, 1.1 * m.parts()[thigh].cone.a, 1e-12);
  EXPECT_TRUE(s.parts()[m.PartIndex("r_shin")].joint_in_world_zero.isApprox(
      m.parts()[m.PartIndex("r_shin")].joint_in_world_zero));
}

TEST(BodyModel, PartScaleOfEachHalfAxis) {
  const BodyModel m = BodyModel::DefaultAdult();
  const int head = m.PartIndex("head"), neck = m.PartIndex("neck");
  const BodyModel s = m.WithPartScale(head, 1.0, 0.6, 1.3);
  EXPECT_NEAR(s.parts()[head].cone.a, 0.6 * m.parts()[head].cone.a, 1e-12);
  EXPECT_NEAR(s.parts()[head].cone.b, 1.3 * m.parts()[head].cone.b, 1e-12);
  EXPECT_NEAR(s.parts()[head].cone.z2, m.parts()[head].cone.z2, 1e-12);
  EXPECT_NEAR(s.parts()[neck].cone.a, m.parts()[neck].cone.a, 1e-12);
  // The 3-argument form is the equal-axes case.
  const BodyModel e = m.WithPartScale(head, 1.1, 0.8), f = m.WithPartScale(head, 1.1, 0.8, 0.8);
  EXPECT_EQ(e.parts()[head].cone.a, f.parts()[head].cone.a);
  EXPECT_EQ(e.parts()[head].cone.b, f.parts()[head].cone.b);
  EXPECT_EQ(e.parts()[head].cone.z2, f.parts()[head].cone.z2);
}

void ExpectError(const std::string& text, const std::string& fragment) {
  try {
    BodyModel::Parse(text, "bad.body");
    FAIL() << "no error for:\n" << text;
  } catch (const ModelError& e) {
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
  }
}

// IsTwist is geometric (the DOF's axis along its part's cone axis), not by name: on the default model it finds
// exactly the DOFs named ".twist" (16: spine, neck, head, clavicles, arms, hands, thighs, feet), and it follows
// a cone that is turned in its part.
TEST(BodyModel, TwistsAreTheDofsAboutTheirConeAxis) {
  const BodyModel m = BodyModel::DefaultAdult();
  int twists = 0;
  for (int d = 0; d < m.num_joint_dofs(); ++d) {
    const bool named = m.dofs()[d].name.find(".twist") != std::string::npos;
    EXPECT_EQ(m.IsTwist(d), named) << m.dofs()[d].name;
    twists += m.IsTwist(d);
  }
  EXPECT_EQ(twists, 16);
  const std::string text =
      "conetrack-body 1\npart pelvis - joint 0 0 1\ncone pelvis from 0 0 0 to 0 0 0.2 radii 0.1 0.1 scale 1 xaxis 1 0 0\n"
      "part arm pelvis joint 0.2 0 1\ndof arm flex x -90 90\ndof arm roll y -90 90\n"
      "cone arm from 0 0 0 to 0 0.3 0 radii 0.05 0.04 scale 1 xaxis 1 0 0\n";
  const BodyModel sideways = BodyModel::Parse(text, "sideways.body");
  EXPECT_FALSE(sideways.IsTwist(sideways.DofIndex("arm.flex")));
  EXPECT_TRUE(sideways.IsTwist(sideways.DofIndex("arm.roll")));
}

TEST(BodyModel, MalformedFilesNameFileAndLine) {
  const std::string head = "conetrack-body 1\npart pelvis - joint 0 0 1\ncone pelvis from 0 0 0 to 0 0 0.2 radii 0.1 0.1 scale 1 xaxis 1 0 0\n";
  ExpectError("", "bad.body: empty model file");
  ExpectError("part x - joint 0 0 0\n", "bad.body:1: the file must start with 'conetrack-body 1'");
  ExpectError("conetrack-body 2\n", "bad.body:1: unsupported format version");
  ExpectError(head + "part thigh nowhere joint 0 0 0\n", "bad.body:4: unknown parent part 'nowhere'");
  ExpectError(head + "part thigh pelvis joint 0 0 zero\n", "bad.body:4: expected a number for joint position, found 'zero'");
  ExpectError(head + "part thigh pelvis joint 0 0\n", "bad.body:4: expected joint position");
  ExpectError(head + "dof pelvis rx x -10 10\n", "bad.body:4: the root part has the 6 free parameters");
  ExpectError(head + "part a pelvis joint 0 0 0\ndof a flex w -10 10\n", "bad.body:5: expected an axis");
  ExpectError(head + "part a pelvis joint 0 0 0\ndof a flex x 10 20\n", "bad.body:5: limits must contain 0");
  ExpectError(head + "part a pelvis joint 0 0 0\ndof a flex x -10 10 rest -1\n",
              "bad.body:5: the rest prior factor must be >= 0, got -1");
  ExpectError(head + "part a pelvis joint 0 0 0\ndof a flex x -10 10 rest\n", "bad.body:5: expected the rest prior factor");
  ExpectError(head + "part a pelvis joint 0 0 0\ndof a flex x -10 10 rest nan\n",
              "bad.body:5: expected a number for the rest prior factor, found 'nan'");
  ExpectError(head + "part a pelvis joint 0 0 0\ndof a flex x -10 10 weight 2\n", "bad.body:5: unexpected 'weight' at end of line");
  ExpectError(head + "part a pelvis joint 0 0 0\ndof a flex x -10 10 rest 0.5 0.5\n", "bad.body:5: unexpected '0.5' at end of line");
  ExpectError(head + "part a pelvis joint 0 0 0\n", "bad.body: part 'a' has no 'cone' line");
  ExpectError(head + "cone pelvis from 0 0 0 to 0 0 0.2 radii 0.1 0.1 scale 1 xaxis 1 0 0\n", "bad.body:4: part 'pelvis' already has a cone (line 3)");
  ExpectError(head + "part a pelvis joint 0 0 0\ncone a from 0 0 0 to 0 0 0.2 radii -1 0.1 scale 1 xaxis 1 0 0\n",
              "bad.body:5: cone radii must be positive");
  ExpectError(head + "part a pelvis joint 0 0 0\ncone a from 0 0 0 to 0 0 0.2 radii 1 0.1 scale 1 xaxis 0 0 1\n",
              "bad.body:5: the x-axis hint is parallel");
  ExpectError(head + "bone a\n", "bad.body:4: unknown statement 'bone'");
  ExpectError(head + "height 175\n", "bad.body:4: height must be in metres");
  EXPECT_THROW(BodyModel::Load("/nonexistent/model.body"), ModelError);
}

}  // namespace
}  // namespace conetrack::tracker
