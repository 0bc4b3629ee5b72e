// Deterministic elementary functions built only from +, -, *, / and sqrt, which IEEE 754 rounds
// exactly. libm's sin/cos/atan2 may pick CPU-specific code paths (glibc selects FMA variants at
// run time), so results would differ by machine; these do not. Accuracy is within a few ULP
// (checked against libm in tests/core/det_math_test.cc). The kernels follow fdlibm.
#ifndef ATCSIM_SERVER_CORE_DET_MATH_H_
#define ATCSIM_SERVER_CORE_DET_MATH_H_

#include <cmath>

namespace atcsim {
namespace detmath {

inline constexpr double kPi = 3.14159265358979311600e+00;
inline constexpr double kDegToRad = kPi / 180.0;
inline constexpr double kRadToDeg = 180.0 / kPi;

// sin(x) for |x| <= pi/4.
inline double SinKernel(double x) {
  constexpr double kS1 = -1.66666666666666324348e-01, kS2 = 8.33333333332248946124e-03,
                   kS3 = -1.98412698298579493134e-04, kS4 = 2.75573137070700676789e-06,
                   kS5 = -2.50507602534068634195e-08, kS6 = 1.58969099521155010221e-10;
  const double z = x * x;
  const double r = kS2 + z * (kS3 + z * (kS4 + z * (kS5 + z * kS6)));
  return x + x * z * (kS1 + z * r);
}

// cos(x) for |x| <= pi/4.
inline double CosKernel(double x) {
  constexpr double kC1 = 4.16666666666666019037e-02, kC2 = -1.38888888888741095749e-03,
                   kC3 = 2.48015872894767294178e-05, kC4 = -2.75573143513906633035e-07,
                   kC5 = 2.08757232129817482790e-09, kC6 = -1.13596475577881948265e-11;
  const double z = x * x;
  const double r = z * (kC1 + z * (kC2 + z * (kC3 + z * (kC4 + z * (kC5 + z * kC6)))));
  const double hz = 0.5 * z;
  const double w = 1.0 - hz;
  return w + (((1.0 - w) - hz) + z * r);
}

// Sine and cosine of an angle in degrees. Reduction is exact: fmod is exact in IEEE arithmetic,
// and working in degrees avoids reducing by an inexact pi.
inline void SinCosDeg(double deg, double* s, double* c) {
  double a = std::fmod(deg, 360.0);  // (-360, 360), exact
  if (a < 0) a += 360.0;             // [0, 360]; exact for |a| >= 2^-44, close enough below
  // Nearest multiple of 90 degrees; the remainder lies in [-45, 45] and is exact.
  const int quadrant = static_cast<int>(std::floor((a + 45.0) / 90.0));
  const double rem = a - 90.0 * quadrant;
  const double x = rem * kDegToRad;
  const double sk = SinKernel(x), ck = CosKernel(x);
  switch (quadrant & 3) {
    case 0:
      *s = sk;
      *c = ck;
      break;
    case 1:
      *s = ck;
      *c = -sk;
      break;
    case 2:
      *s = -sk;
      *c = -ck;
      break;
    default:
      *s = -ck;
      *c = sk;
      break;
  }
}

// fdlibm's atan constants: the reduction points' atan split into high and low parts, and the
// series coefficients.
inline constexpr double kAtanHi[] = {4.63647609000806093515e-01, 7.85398163397448278999e-01,
                                     9.82793723247329054082e-01, 1.57079632679489655800e+00};
inline constexpr double kAtanLo[] = {2.26987774529616870924e-17, 3.06161699786838301793e-17,
                                     1.39033110312309984516e-17, 6.12323399573676603587e-17};

// x * (the series of atan(x)/x - 1): atan(x) ~= x - AtanSeries(x) for the reduced x.
inline double AtanSeries(double x) {
  constexpr double kT[] = {
      3.33333333333329318027e-01,  -1.99999999998764832476e-01, 1.42857142725034663711e-01,
      -1.11111104054623557880e-01, 9.09088713343650656196e-02,  -7.69187620504482999495e-02,
      6.66107313738753120669e-02,  -5.83357013379057348645e-02, 4.97687799461593236017e-02,
      -3.65315727442169155270e-02, 1.62858201153657823623e-02};
  const double z = x * x;
  const double w = z * z;
  const double s1 =
      z * (kT[0] + w * (kT[2] + w * (kT[4] + w * (kT[6] + w * (kT[8] + w * kT[10])))));
  const double s2 = w * (kT[1] + w * (kT[3] + w * (kT[5] + w * (kT[7] + w * kT[9]))));
  return x * (s1 + s2);
}

// atan(x) for x >= 0 (fdlibm's argument reduction and polynomial).
inline double AtanNonNegative(double x) {
  int id;
  if (x < 0.4375) {
    id = -1;
  } else if (x < 0.6875) {
    id = 0;
    x = (2.0 * x - 1.0) / (2.0 + x);
  } else if (x < 1.1875) {
    id = 1;
    x = (x - 1.0) / (x + 1.0);
  } else if (x < 2.4375) {
    id = 2;
    x = (x - 1.5) / (1.0 + 1.5 * x);
  } else {
    id = 3;
    x = -1.0 / x;
  }
  if (id < 0) return x - AtanSeries(x);
  return kAtanHi[id] - ((AtanSeries(x) - kAtanLo[id]) - x);
}

// AtanNonNegative(x) for 0 <= x <= 1, bit for bit, with selects instead of branches so loops
// over it vectorise and random drifts cost no mispredictions. The three bands' reductions are
// written as one (a x - b) / (c + d x) whose coefficients make each band's IEEE operations the
// same as AtanNonNegative's: 1 x and x / 1 are exact, and 0 - (s - x) == x - s here.
inline double AtanUnit(double x) {
  const bool band_low = x < 0.4375;
  const bool band_0 = !band_low & (x < 0.6875);  // & not &&: no branch
  const double a = band_0 ? 2.0 : 1.0;
  const double b = band_low ? 0.0 : 1.0;
  const double c = band_0 ? 2.0 : 1.0;
  const double d = band_low ? 0.0 : 1.0;
  const double hi = band_low ? 0.0 : (band_0 ? kAtanHi[0] : kAtanHi[1]);
  const double lo = band_low ? 0.0 : (band_0 ? kAtanLo[0] : kAtanLo[1]);
  const double r = (a * x - b) / (c + d * x);
  return hi - ((AtanSeries(r) - lo) - r);
}

// |atan2(y, x)| in radians, in [0, pi], for finite y and x, without branches; 0 for (0, 0).
inline double AbsAtan2(double y, double x) {
  const double ay = std::fabs(y), ax = std::fabs(x);
  const bool swap = ay > ax;
  const double num = swap ? ax : ay;
  const double den = swap ? ay : ax;  // 0 only for (0, 0), where 0 / 1 gives atan 0
  const double t = AtanUnit(num / (den == 0.0 ? 1.0 : den));
  const double r = swap ? kPi / 2 - t : t;
  return x < 0 ? kPi - r : r;
}

// atan2(y, x) in radians, in (-pi, pi], for finite y and x; atan2(0, 0) is 0.
inline double Atan2(double y, double x) {
  const double r = AbsAtan2(y, x);
  return y < 0 ? -r : r;
}

// Bearing of the vector (east, north) in degrees clockwise from north, in [0, 360).
inline double BearingDeg(double east, double north) {
  double b = Atan2(east, north) * kRadToDeg;
  if (b < 0) b += 360.0;
  if (b >= 360.0) b -= 360.0;
  return b;
}

// Wraps an angle in degrees to (-180, 180].
inline double WrapDeg180(double deg) {
  double a = std::fmod(deg, 360.0);
  if (a > 180.0) a -= 360.0;
  if (a <= -180.0) a += 360.0;
  return a;
}

}  // namespace detmath
}  // namespace atcsim

#endif  // ATCSIM_SERVER_CORE_DET_MATH_H_
