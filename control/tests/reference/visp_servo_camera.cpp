// Reference free-flying camera servo runs from ViSP 3.5 (vpServo + vpSimulatorCamera) for
// `hvs servo-camera`. Build and run from the repository root:
//   g++ -O1 -o /tmp/visp_servo_camera control/tests/reference/visp_servo_camera.cpp $(pkg-config --cflags --libs visp)
//   /tmp/visp_servo_camera > control/tests/reference/visp_servo_camera.json
//
// Four points at the corners of a 0.2 m square (marker order, object y up), eye-in-hand IBVS
// in normalized coordinates, lambda 0.5 (or adaptive), dt 0.04 s, the camera moved by
// wMc = wMc * exp(v dt) (vpExponentialMap::direct). Each iteration: measure s; stop when
// |s - s*|^2 < 1e-4; else apply v. vpSimulatorCamera's velocity limits are lifted.
#include <cstdio>
#include <visp3/core/vpHomogeneousMatrix.h>
#include <visp3/core/vpPoint.h>
#include <visp3/robot/vpSimulatorCamera.h>
#include <visp3/visual_features/vpFeatureBuilder.h>
#include <visp3/visual_features/vpFeaturePoint.h>
#include <visp3/vs/vpAdaptiveGain.h>
#include <visp3/vs/vpServo.h>

static const double kSquare[4][2] = {{-0.1, 0.1}, {0.1, 0.1}, {0.1, -0.1}, {-0.1, -0.1}};

static void run(const char *name, const double start[6], const double goal[6], vpServo::vpServoIteractionMatrixType type,
                bool adaptive, bool last) {
  vpHomogeneousMatrix cMo(start[0], start[1], start[2], start[3], start[4], start[5]);
  vpHomogeneousMatrix cdMo(goal[0], goal[1], goal[2], goal[3], goal[4], goal[5]);
  vpHomogeneousMatrix wMo; // world = object frame
  vpSimulatorCamera robot;
  robot.setSamplingTime(0.04);
  robot.setMaxTranslationVelocity(1e6);
  robot.setMaxRotationVelocity(1e6);
  robot.setPosition(wMo * cMo.inverse());
  vpServo task;
  task.setServo(vpServo::EYEINHAND_CAMERA);
  task.setInteractionMatrixType(type, vpServo::PSEUDO_INVERSE);
  vpAdaptiveGain gain(4.0, 0.4, 30.0);
  if (adaptive) task.setLambda(gain); else task.setLambda(0.5);
  vpPoint point[4];
  vpFeaturePoint p[4], pd[4];
  for (int i = 0; i < 4; i++) {
    point[i].setWorldCoordinates(kSquare[i][0], kSquare[i][1], 0.0);
    point[i].track(cdMo);
    vpFeatureBuilder::create(pd[i], point[i]);
    point[i].track(cMo);
    vpFeatureBuilder::create(p[i], point[i]);
    task.addFeature(p[i], pd[i]);
  }
  std::printf("\"%s\": {\"start\": [%.17g, %.17g, %.17g, %.17g, %.17g, %.17g], \"goal\": [%.17g, %.17g, %.17g, %.17g, %.17g, %.17g], \"trajectory\": [\n",
              name, start[0], start[1], start[2], start[3], start[4], start[5], goal[0], goal[1], goal[2], goal[3], goal[4], goal[5]);
  int iter = 0;
  bool converged = false;
  for (; iter < 2000; iter++) {
    vpHomogeneousMatrix wMc;
    robot.getPosition(wMc);
    cMo = wMc.inverse() * wMo;
    for (int i = 0; i < 4; i++) {
      point[i].track(cMo);
      vpFeatureBuilder::create(p[i], point[i]);
    }
    vpColVector v = task.computeControlLaw();
    double e2 = task.getError().sumSquare();
    std::printf("%s{\"e2\": %.17g, \"v\": [%.17g, %.17g, %.17g, %.17g, %.17g, %.17g]}", iter ? ",\n" : "", e2, v[0], v[1], v[2], v[3], v[4], v[5]);
    if (e2 < 1e-4) {
      converged = true;
      break;
    }
    robot.setVelocity(vpRobot::CAMERA_FRAME, v);
  }
  vpHomogeneousMatrix wMc;
  robot.getPosition(wMc);
  cMo = wMc.inverse() * wMo;
  std::printf("],\n\"iterations\": %d, \"converged\": %s, \"final_camera_from_object\": [", iter, converged ? "true" : "false");
  for (int r = 0; r < 4; r++) {
    std::printf("%s[%.17g, %.17g, %.17g, %.17g]", r ? ", " : "", cMo[r][0], cMo[r][1], cMo[r][2], cMo[r][3]);
  }
  std::printf("]}%s\n", last ? "" : ",");
}

int main() {
  std::printf("{\"generator\": \"control/tests/reference/visp_servo_camera.cpp\", \"tools\": {\"visp\": \"%d.%d.%d\"}, \"dt\": 0.04, \"stop_e2\": 1e-4, \"square_side\": 0.2,\n",
              VISP_VERSION_MAJOR, VISP_VERSION_MINOR, VISP_VERSION_PATCH);
  const double start_a[6] = {0.05, -0.03, 0.9, 0.1, -0.15, 0.4};
  const double start_b[6] = {-0.1, 0.08, 1.2, -0.2, 0.25, -0.6};
  const double goal[6] = {0.0, 0.0, 0.5, 0.0, 0.0, 0.0};
  run("ibvs_current", start_a, goal, vpServo::CURRENT, false, false);
  run("ibvs_mean", start_b, goal, vpServo::MEAN, false, false);
  run("ibvs_desired", start_b, goal, vpServo::DESIRED, false, false);
  run("ibvs_adaptive", start_a, goal, vpServo::CURRENT, true, true);
  std::printf("}\n");
  return 0;
}
