// Reference visual-servoing numbers from ViSP 3.5 for hvs-control's tests.
//
// Build and run from the repository root (Debian: apt-get install libvisp-dev):
//   g++ -O1 -o /tmp/visp_reference control/tests/reference/visp_reference.cpp $(pkg-config --cflags --libs visp)
//   /tmp/visp_reference > control/tests/reference/visp.json
//
// For camera poses cMo around four points at the corners of a 0.2 m square (in the marker's
// order: top-left, top-right, bottom-right, bottom-left with the object's y up), it prints
// vpFeaturePoint interaction matrices (normalized coordinates), vpServo eye-in-hand IBVS
// velocities for the CURRENT, DESIRED and MEAN interaction matrices (pseudo-inverse,
// lambda 0.5) and with an adaptive gain, the interaction matrix of vpFeatureThetaU (cdRc),
// vpAdaptiveGain values and vpThetaUVector of rotations near 0 and pi.
#include <cmath>
#include <cstdio>
#include <random>
#include <string>

#include <visp3/core/vpHomogeneousMatrix.h>
#include <visp3/core/vpPoint.h>
#include <visp3/core/vpThetaUVector.h>
#include <visp3/visual_features/vpFeatureBuilder.h>
#include <visp3/visual_features/vpFeaturePoint.h>
#include <visp3/visual_features/vpFeatureThetaU.h>
#include <visp3/vs/vpAdaptiveGain.h>
#include <visp3/vs/vpServo.h>

static void print_matrix(const char *name, const vpMatrix &m, bool comma = true) {
  std::printf("\"%s\": [", name);
  for (unsigned r = 0; r < m.getRows(); r++) {
    std::printf("%s[", r ? ", " : "");
    for (unsigned c = 0; c < m.getCols(); c++) std::printf("%s%.17g", c ? ", " : "", m[r][c]);
    std::printf("]");
  }
  std::printf("]%s\n", comma ? "," : "");
}

static void print_vector(const char *name, const vpColVector &v, bool comma = true) {
  std::printf("\"%s\": [", name);
  for (unsigned i = 0; i < v.getRows(); i++) std::printf("%s%.17g", i ? ", " : "", v[i]);
  std::printf("]%s\n", comma ? "," : "");
}

static void print_pose(const char *name, const vpHomogeneousMatrix &M) {
  vpMatrix m(4, 4);
  for (unsigned r = 0; r < 4; r++)
    for (unsigned c = 0; c < 4; c++) m[r][c] = M[r][c];
  print_matrix(name, m);
}

static const double kSquare[4][2] = {{-0.1, 0.1}, {0.1, 0.1}, {0.1, -0.1}, {-0.1, -0.1}};

static vpColVector servo(const vpHomogeneousMatrix &cMo, const vpHomogeneousMatrix &cdMo,
                         vpServo::vpServoIteractionMatrixType type, const vpAdaptiveGain *adaptive,
                         vpMatrix *L_out) {
  vpServo task;
  task.setServo(vpServo::EYEINHAND_CAMERA);
  task.setInteractionMatrixType(type, vpServo::PSEUDO_INVERSE);
  if (adaptive) task.setLambda(*adaptive); else task.setLambda(0.5);
  vpFeaturePoint p[4], pd[4];
  for (int i = 0; i < 4; i++) {
    vpPoint point(kSquare[i][0], kSquare[i][1], 0.0);
    point.track(cdMo);
    vpFeatureBuilder::create(pd[i], point);
    point.track(cMo);
    vpFeatureBuilder::create(p[i], point);
    task.addFeature(p[i], pd[i]);
  }
  vpColVector v = task.computeControlLaw();
  if (L_out) *L_out = task.getInteractionMatrix();
  return v;
}

int main() {
  std::mt19937_64 rng(2020);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::printf("{\n\"generator\": \"control/tests/reference/visp_reference.cpp\",\n");
  std::printf("\"tools\": {\"visp\": \"%d.%d.%d\"},\n", VISP_VERSION_MAJOR, VISP_VERSION_MINOR, VISP_VERSION_PATCH);
  std::printf("\"square_side\": 0.2,\n\"lambda\": 0.5,\n");
  vpAdaptiveGain adaptive(4.0, 0.4, 30.0);
  std::printf("\"adaptive\": {\"gain_at_zero\": 4.0, \"gain_at_infinity\": 0.4, \"slope_at_zero\": 30.0, \"values\": [");
  const double xs[] = {0.0, 0.01, 0.05, 0.1, 0.5, 2.0};
  for (int i = 0; i < 6; i++) std::printf("%s[%.17g, %.17g]", i ? ", " : "", xs[i], adaptive.value(xs[i]));
  std::printf("]},\n\"cases\": [\n");
  const int n = 12;
  for (int k = 0; k < n; k++) {
    vpHomogeneousMatrix cMo(0.15 * u(rng), 0.15 * u(rng), 0.9 + 0.3 * u(rng), 0.4 * u(rng), 0.4 * u(rng), 0.8 * u(rng));
    vpHomogeneousMatrix cdMo(0.02 * u(rng), 0.02 * u(rng), 0.5 + 0.05 * u(rng), 0.05 * u(rng), 0.05 * u(rng), 0.1 * u(rng));
    std::printf("{\n");
    print_pose("camera_from_object", cMo);
    print_pose("camera_desired_from_object", cdMo);
    // Current and desired features (x, y, Z) and each point's own interaction matrix.
    vpMatrix feats(4, 6), Lc(8, 6);
    for (int i = 0; i < 4; i++) {
      vpPoint point(kSquare[i][0], kSquare[i][1], 0.0);
      vpFeaturePoint f;
      point.track(cdMo);
      feats[i][3] = point.get_x(); feats[i][4] = point.get_y(); feats[i][5] = point.get_Z();
      point.track(cMo);
      vpFeatureBuilder::create(f, point);
      feats[i][0] = f.get_x(); feats[i][1] = f.get_y(); feats[i][2] = f.get_Z();
      vpMatrix Li = f.interaction();
      for (int c = 0; c < 6; c++) { Lc[2 * i][c] = Li[0][c]; Lc[2 * i + 1][c] = Li[1][c]; }
    }
    print_matrix("features_x_y_z_xd_yd_zd", feats);
    print_matrix("interaction_current", Lc);
    vpMatrix L;
    print_vector("v_current", servo(cMo, cdMo, vpServo::CURRENT, nullptr, &L));
    print_vector("v_desired", servo(cMo, cdMo, vpServo::DESIRED, nullptr, nullptr));
    print_vector("v_mean", servo(cMo, cdMo, vpServo::MEAN, nullptr, &L));
    print_matrix("interaction_mean", L);
    print_vector("v_current_adaptive", servo(cMo, cdMo, vpServo::CURRENT, &adaptive, nullptr));
    // theta-u feature of c*Rc and its interaction matrix (omega in the current camera frame).
    vpHomogeneousMatrix cdMc = cdMo * cMo.inverse();
    vpFeatureThetaU tu(vpFeatureThetaU::cdRc);
    tu.buildFrom(cdMc);
    vpMatrix Ltu = tu.interaction();
    vpColVector tuv(3);
    for (int i = 0; i < 3; i++) tuv[i] = tu[i];
    print_vector("theta_u_cdRc", tuv);
    print_matrix("interaction_theta_u_cdRc", Ltu, false);
    std::printf("}%s\n", k + 1 < n ? "," : "");
  }
  std::printf("],\n\"theta_u\": [\n");
  // Rotations near 0, generic and near pi: the rotation matrix and ViSP's theta-u.
  const double angles[] = {1e-9, 1e-5, 0.3, 1.5, 2.5, M_PI - 1e-3, M_PI - 1e-6, M_PI - 1e-9};
  for (int k = 0; k < 8; k++) {
    vpColVector axis(3);
    axis[0] = u(rng); axis[1] = u(rng); axis[2] = u(rng);
    axis.normalize();
    vpThetaUVector tu0(angles[k] * axis[0], angles[k] * axis[1], angles[k] * axis[2]);
    vpRotationMatrix R(tu0);
    vpThetaUVector tu(R);
    vpMatrix Rm(3, 3);
    for (int r = 0; r < 3; r++) for (int c = 0; c < 3; c++) Rm[r][c] = R[r][c];
    std::printf("{");
    print_matrix("rotation", Rm);
    vpColVector t(3);
    for (int i = 0; i < 3; i++) t[i] = tu[i];
    print_vector("theta_u", t, false);
    std::printf("}%s\n", k + 1 < 8 ? "," : "");
  }
  std::printf("]\n}\n");
  return 0;
}
