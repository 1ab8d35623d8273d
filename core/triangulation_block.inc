// Included twice by core/triangulation.cpp (inside its anonymous namespace), once per target:
// the Mid2 blocks of triangulate_batch() for PTZ_MID2_BLOCK_TARGET: PTZ_MID2_COMPUTE (the
// formulas, lane-wise), PTZ_MID2_BLOCK (rays gathered from and results scattered to arrays of
// structs, with the lane gather PTZ_MID2_GATHER) and PTZ_MID2_BLOCK_COLUMNS (whole vectors
// loaded from and stored to columns). GCC vectorises a block well only when the template itself
// carries the target (without one it splits the wide vectors into SSE2 halves before inlining),
// and an always_inline function cannot be inlined into a caller with fewer target features: hence
// one copy of the same source per target. Not a header of its own.
// One field of kN consecutive rays as a vector, built as one expression (element stores into
// vectors in memory would stall on store forwarding).
template <typename V, size_t... kI>
__attribute__((always_inline, target(PTZ_MID2_BLOCK_TARGET))) inline void PTZ_MID2_GATHER(
    const Ray* r, size_t offset, std::index_sequence<kI...>, V* out) {
  *out = V{reinterpret_cast<const double*>(r + kI)[offset]...};
}

// Mid2 on kN pairs: the formulas of mid2_fast() lane-wise, branch-free (garbage in lanes whose
// status says the field is not set; the stores below select NaN / zero for them).
template <typename V, typename M>
__attribute__((always_inline, target(PTZ_MID2_BLOCK_TARGET))) inline void PTZ_MID2_COMPUTE(
    const Mid2LaneRays<V>& in, const TriangulationOptions& options, Mid2LaneResults<V>* res) {
  constexpr int kN = static_cast<int>(sizeof(V) / sizeof(double));
  using V4 = V;  // the formulas below read as in the four-lane original
  using M4 = M;
  const V4* const oa = in.oa;
  const V4* const da = in.da;
  const V4* const ob = in.ob;
  const V4* const db = in.db;
  const V4 sa = in.sa, sb = in.sb;
  const V4 zero = V4{} * 0.0;
  const V4 one = zero + 1.0, half = zero + 0.5;
  const double eps = std::numeric_limits<double>::epsilon();
  // ray_ok(): finite (x - x == 0), sigma >= 0, non-zero direction whose squared norm is finite
  // (as in mid2_fast()); then non-coincident origins.
  V4 fin_a = (oa[0] - oa[0]) + (oa[1] - oa[1]) + (oa[2] - oa[2]);
  fin_a += (da[0] - da[0]) + (da[1] - da[1]) + (da[2] - da[2]);
  fin_a += sa - sa;
  V4 fin_b = (ob[0] - ob[0]) + (ob[1] - ob[1]) + (ob[2] - ob[2]);
  fin_b += (db[0] - db[0]) + (db[1] - db[1]) + (db[2] - db[2]);
  fin_b += sb - sb;
  const V4 na2 = da[0] * da[0] + da[1] * da[1] + da[2] * da[2];
  const V4 nb2 = db[0] * db[0] + db[1] * db[1] + db[2] * db[2];
  const V4 t[3] = {ob[0] - oa[0], ob[1] - oa[1], ob[2] - oa[2]};
  const V4 t2 = t[0] * t[0] + t[1] * t[1] + t[2] * t[2];
  const M4 input_ok = (fin_a == zero) & (fin_b == zero) & (sa >= zero) & (sb >= zero) &
                      (na2 > zero) & (nb2 > zero) & ((na2 - na2) == zero) & ((nb2 - nb2) == zero) &
                      (t2 > zero) & ((t2 - t2) == zero);
  // unit(): directions within 4 eps of unit length are used as they are.
  const V4 tol = zero + 4.0 * eps;
  const M4 a_unit = ~((na2 - one > tol) | (one - na2 > tol));
  const M4 b_unit = ~((nb2 - one > tol) | (one - nb2 > tol));
  V4 v0[3] = {da[0], da[1], da[2]}, v1[3] = {db[0], db[1], db[2]};
  // The divide/square-root unit is the bottleneck: normalise only when a lane needs it.
  bool all_unit = true;
  PTZ_UNROLL
  for (int l = 0; l < kN; ++l) all_unit = all_unit && a_unit[l] != 0 && b_unit[l] != 0;
  if (!all_unit) {
    V4 na, nb;
    sqrtv(na2, &na);
    sqrtv(nb2, &nb);
    PTZ_UNROLL
    for (int k = 0; k < 3; ++k) {
      v0[k] = a_unit ? da[k] : da[k] / na;
      v1[k] = b_unit ? db[k] : db[k] / nb;
    }
  }
  const V4 c[3] = {v0[1] * v1[2] - v0[2] * v1[1], v0[2] * v1[0] - v0[0] * v1[2],
                   v0[0] * v1[1] - v0[1] * v1[0]};
  const V4 c2 = c[0] * c[0] + c[1] * c[1] + c[2] * c[2];
  const V4 d = v0[0] * v1[0] + v0[1] * v1[1] + v0[2] * v1[2];
  V4 cn;
  sqrtv(c2, &cn);
  const M4 not_parallel = c2 > zero + kParallelEps * kParallelEps * eps * eps;
  const V4 inv_c2 = one / c2;
  const V4 txv1[3] = {t[1] * v1[2] - t[2] * v1[1], t[2] * v1[0] - t[0] * v1[2],
                      t[0] * v1[1] - t[1] * v1[0]};
  const V4 txv0[3] = {t[1] * v0[2] - t[2] * v0[1], t[2] * v0[0] - t[0] * v0[2],
                      t[0] * v0[1] - t[1] * v0[0]};
  const V4 s_num = txv1[0] * c[0] + txv1[1] * c[1] + txv1[2] * c[2];
  const V4 u_num = txv0[0] * c[0] + txv0[1] * c[1] + txv0[2] * c[2];
  V4 l0, l1;  // Mid2 depths by the law of sines
  sqrtv(V4((txv1[0] * txv1[0] + txv1[1] * txv1[1] + txv1[2] * txv1[2]) * inv_c2), &l0);
  sqrtv(V4((txv0[0] * txv0[0] + txv0[1] * txv0[1] + txv0[2] * txv0[2]) * inv_c2), &l1);
  V4 x[3];
  PTZ_UNROLL
  for (int k = 0; k < 3; ++k) x[k] = half * (l0 * v0[k] + t[k] + l1 * v1[k]);
  const V4 xv0 = x[0] * v0[0] + x[1] * v0[1] + x[2] * v0[2];
  const V4 xv1 = x[0] * v1[0] + x[1] * v1[1] + x[2] * v1[2];
  const V4 tv1 = t[0] * v1[0] + t[1] * v1[1] + t[2] * v1[2];
  const M4 in_front = (s_num > zero) & (u_num > zero) & (xv0 > zero) & (xv1 - tv1 > zero);
  const V4 sigma_p2 = sa * sa + sb * sb;
  // Thresholds in double, as in mid2_fast().
  const V4 min_rad2 = zero + options.min_parallax_rad * options.min_parallax_rad;
  const V4 sig_thr2 = (zero + options.min_parallax_sigmas * options.min_parallax_sigmas) * sigma_p2;
  const V4 tan_min2 = min_rad2 > sig_thr2 ? min_rad2 : sig_thr2;
  const M4 low = ~(c2 >= zero + kPrecisionParallaxEps * kPrecisionParallaxEps * eps * eps) |
                 ((d > zero) & (c2 < d * d * tan_min2));
  const V4 r2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2];

  // The covariance of mid2_fast(), lane-wise (garbage in lanes that are not valid; never stored).
  V4 cov[6] = {};
  V4 range, range_sigma = zero + std::numeric_limits<double>::quiet_NaN();
  if (options.compute_covariance) {
    const V4 inv_r2 = one / r2;
    const V4 inv_cn = cn * inv_c2;
    const V4 inv_l0l1 = one / (l0 * l1);  // one divide for both reciprocals
    const V4 inv_l0 = l1 * inv_l0l1, inv_l1 = l0 * inv_l0l1;
    const V4 tv0 = t[0] * v0[0] + t[1] * v0[1] + t[2] * v0[2];
    const V4 tc = (t[0] * c[0] + t[1] * c[1] + t[2] * c[2]) * inv_cn;
    const V4 te0 = u_num * inv_cn, te1 = s_num * inv_cn;
    const V4 h0c = -tc * tv0 * inv_l1 * inv_c2;
    const V4 h0e = -(te0 * tv0 * inv_l1 * inv_cn + l1 * d) * inv_cn;
    const V4 g1c = -tc * tv1 * inv_l0 * inv_c2;
    const V4 g1e = (l0 * d - te1 * tv1 * inv_l0 * inv_cn) * inv_cn;
    const V4 ha = half * sa, hb = half * sb;
    const V4 k00c = ha * l0 * inv_cn, k00v = ha * h0c, k10c = hb * l1 * inv_cn, k10v = hb * g1c;
    const V4 alpha = ha * (h0e - l0 * inv_cn), beta = hb * (l1 * inv_cn + g1e);
    const V4 a2 = alpha * alpha, b2 = beta * beta;
    V4 w00[3], w10[3], a2v1[3], b2v0[3];
    PTZ_UNROLL
    for (int k = 0; k < 3; ++k) {
      w00[k] = k00c * c[k] + k00v * v1[k];
      w10[k] = k10c * c[k] + k10v * v0[k];
      a2v1[k] = a2 * v1[k];
      b2v0[k] = b2 * v0[k];
    }
    int e = 0;
    PTZ_UNROLL
    for (int i = 0; i < 3; ++i) {
      PTZ_UNROLL
      for (int j = i; j < 3; ++j) {
        cov[e++] = w00[i] * w00[j] + w10[i] * w10[j] + a2v1[i] * v1[j] + b2v0[i] * v0[j];
      }
    }
    const V4 p0 = x[0] * w00[0] + x[1] * w00[1] + x[2] * w00[2];
    const V4 p2 = x[0] * w10[0] + x[1] * w10[1] + x[2] * w10[2];
    const V4 p1 = alpha * xv1, p3 = beta * xv0;
    sqrtv(V4((p0 * p0 + p1 * p1 + p2 * p2 + p3 * p3) * inv_r2), &range_sigma);
  }
  sqrtv(r2, &range);

  // Every output field selected lane-wise, then stored without a branch (lanes of one block mix
  // valid and invalid results at random in low-parallax scenes: branches would mispredict).
  const M4 all_valid = input_ok & not_parallel & in_front & ~low;
  const M4 has_point = input_ok & not_parallel;
  const V4 nan = zero + std::numeric_limits<double>::quiet_NaN();
  const auto code = [](TriangulationStatus s) { return static_cast<double>(static_cast<int>(s)); };
  res->status =
      input_ok ? (not_parallel ? (in_front ? (low ? zero + code(TriangulationStatus::kLowParallax)
                                                  : zero + code(TriangulationStatus::kValid))
                                           : zero + code(TriangulationStatus::kBehindCamera))
                               : zero + code(TriangulationStatus::kParallel))
               : zero + code(TriangulationStatus::kInvalidInput);
  PTZ_UNROLL
  for (int k = 0; k < 3; ++k) res->point[k] = has_point ? oa[k] + x[k] : nan;
  res->sin_parallax = input_ok ? cn : nan;
  res->cos_parallax = input_ok ? d : nan;
  res->range = all_valid ? range : nan;
  res->range_sigma = all_valid ? range_sigma : nan;
  PTZ_UNROLL
  for (int e = 0; e < 6; ++e) res->cov[e] = all_valid ? cov[e] : zero;
}

// 8 x 8 transpose of doubles: out[l][i] = r[i][l] (unpack pairs, then 256-bit and 512-bit
// halves: 24 shuffles).
// A template (D = __m512d) so that the AVX2 copy never compiles it.
template <typename D>
__attribute__((always_inline, target(PTZ_MID2_BLOCK_TARGET))) inline void PTZ_MID2_TRANSPOSE8(
    const D* r, D* out) {
  constexpr __mmask8 kAll = 0xFF;  // zero-masked forms: see the block's stores below
  D a[8], b[8];
  PTZ_UNROLL
  for (int i = 0; i < 8; i += 2) {
    a[i] = _mm512_maskz_unpacklo_pd(kAll, r[i], r[i + 1]);      // r_i[0] r_i+1[0] r_i[2] ...
    a[i + 1] = _mm512_maskz_unpackhi_pd(kAll, r[i], r[i + 1]);  // lanes 1, 3, 5, 7
  }
  // Within each group of four rows: 128-bit blocks (lanes 0,4 | 2,6) and (1,5 | 3,7).
  const __m512i lo = _mm512_setr_epi64(0, 1, 8, 9, 4, 5, 12, 13);
  const __m512i hi = _mm512_setr_epi64(2, 3, 10, 11, 6, 7, 14, 15);
  PTZ_UNROLL
  for (int g = 0; g < 8; g += 4) {
    b[g + 0] = _mm512_maskz_permutex2var_pd(kAll, a[g + 0], lo, a[g + 2]);  // lanes 0 and 4
    b[g + 1] = _mm512_maskz_permutex2var_pd(kAll, a[g + 1], lo, a[g + 3]);  // lanes 1 and 5
    b[g + 2] = _mm512_maskz_permutex2var_pd(kAll, a[g + 0], hi, a[g + 2]);  // lanes 2 and 6
    b[g + 3] = _mm512_maskz_permutex2var_pd(kAll, a[g + 1], hi, a[g + 3]);  // lanes 3 and 7
  }
  PTZ_UNROLL
  for (int l = 0; l < 4; ++l) {
    out[l] = _mm512_maskz_shuffle_f64x2(kAll, b[l], b[4 + l], 0x44);      // lane l: rows 0-7
    out[l + 4] = _mm512_maskz_shuffle_f64x2(kAll, b[l], b[4 + l], 0xEE);  // lane l + 4
  }
}

// Mid2 on the kN pairs ra[0..kN), rb[0..kN) into out[0..kN) (arrays of structs).
template <typename V, typename M>
__attribute__((always_inline, target(PTZ_MID2_BLOCK_TARGET))) inline void PTZ_MID2_BLOCK(
    const Ray* ra, const Ray* rb, Triangulation* out, const TriangulationOptions& options) {
  constexpr int kN = static_cast<int>(sizeof(V) / sizeof(double));
  const auto lanes = std::make_index_sequence<kN>{};
  static_assert(sizeof(Ray) == 7 * sizeof(double), "Ray: origin, direction, sigma");
  Mid2LaneRays<V> in;
  PTZ_UNROLL
  for (size_t k = 0; k < 3; ++k) {
    PTZ_MID2_GATHER(ra, k, lanes, &in.oa[k]);
    PTZ_MID2_GATHER(ra, 3 + k, lanes, &in.da[k]);
    PTZ_MID2_GATHER(rb, k, lanes, &in.ob[k]);
    PTZ_MID2_GATHER(rb, 3 + k, lanes, &in.db[k]);
  }
  PTZ_MID2_GATHER(ra, 6, lanes, &in.sa);
  PTZ_MID2_GATHER(rb, 6, lanes, &in.sb);
  Mid2LaneResults<V> res;
  PTZ_MID2_COMPUTE<V, M>(in, options, &res);
  const V& status = res.status;
  const V* const point = res.point;
  const V* const cov = res.cov;
  const V &range_out = res.range, &sigma_out = res.range_sigma;
  const V &sin_out = res.sin_parallax, &cos_out = res.cos_parallax;
  if constexpr (sizeof(V) == 64) {
    // Eight lanes: two 8 x 8 transposes turn the field vectors into each result's first and
    // second 64 bytes (24 shuffles each), stored whole; the last 16 bytes (cosine, grazing) are a
    // 128-bit block of an unpacked pair. 24 stores per block instead of 144 scalar ones (the
    // store port was this path's limit).
    static_assert(sizeof(Triangulation) == 18 * sizeof(double), "Triangulation: 144 bytes");
    // The zero-masked intrinsics with every lane selected: the plain forms' undefined
    // pass-through operand trips GCC 12's -Wmaybe-uninitialized.
    constexpr __mmask8 kAll = 0xFF;
#define PTZ_M512(v) reinterpret_cast<__m512d>(v)
    // Status in the low 32 bits of its 8-byte slot (the enum's int, then padding).
    const __m512d code = _mm512_castsi512_pd(_mm512_maskz_cvttpd_epi64(kAll, PTZ_M512(status)));
    const __m512d first[8] = {code,
                              PTZ_M512(point[0]),
                              PTZ_M512(point[1]),
                              PTZ_M512(point[2]),
                              PTZ_M512(cov[0]),
                              PTZ_M512(cov[1]),
                              PTZ_M512(cov[2]),
                              PTZ_M512(cov[1])};
    const __m512d second[8] = {PTZ_M512(cov[3]),    PTZ_M512(cov[4]),    PTZ_M512(cov[2]),
                               PTZ_M512(cov[4]),    PTZ_M512(cov[5]),    PTZ_M512(range_out),
                               PTZ_M512(sigma_out), PTZ_M512(sin_out)};
    __m512d first_t[8], second_t[8];
    PTZ_MID2_TRANSPOSE8(first, first_t);
    PTZ_MID2_TRANSPOSE8(second, second_t);
    const __m512d nan = _mm512_set1_pd(std::numeric_limits<double>::quiet_NaN());
    const __m512d tail_even = _mm512_maskz_unpacklo_pd(kAll, PTZ_M512(cos_out), nan);  // l even
    const __m512d tail_odd = _mm512_maskz_unpackhi_pd(kAll, PTZ_M512(cos_out), nan);   // l odd
#undef PTZ_M512
    __m128d tail[8];
    constexpr __mmask8 kPair = 0x3;
    tail[0] = _mm512_maskz_extractf64x2_pd(kPair, tail_even, 0);
    tail[1] = _mm512_maskz_extractf64x2_pd(kPair, tail_odd, 0);
    tail[2] = _mm512_maskz_extractf64x2_pd(kPair, tail_even, 1);
    tail[3] = _mm512_maskz_extractf64x2_pd(kPair, tail_odd, 1);
    tail[4] = _mm512_maskz_extractf64x2_pd(kPair, tail_even, 2);
    tail[5] = _mm512_maskz_extractf64x2_pd(kPair, tail_odd, 2);
    tail[6] = _mm512_maskz_extractf64x2_pd(kPair, tail_even, 3);
    tail[7] = _mm512_maskz_extractf64x2_pd(kPair, tail_odd, 3);
    PTZ_UNROLL
    for (int l = 0; l < kN; ++l) {
      double* to = reinterpret_cast<double*>(out + l);
      _mm512_storeu_pd(to, first_t[l]);
      _mm512_storeu_pd(to + 8, second_t[l]);
      _mm_storeu_pd(to + 16, tail[l]);
    }
    return;
  }
  // Unrolled: lane indices become constants (extracts instead of indexed loads).
#pragma GCC unroll 8
  for (int l = 0; l < kN; ++l) {
    Triangulation& r = out[l];
    r.status = static_cast<TriangulationStatus>(static_cast<int>(status[l]));
    r.point = Eigen::Vector3d(point[0][l], point[1][l], point[2][l]);
    r.range_m = range_out[l];
    r.range_sigma_m = sigma_out[l];
    r.sin_parallax = sin_out[l];
    r.cos_parallax = cos_out[l];
    r.grazing_rad = std::numeric_limits<double>::quiet_NaN();
    const double c00 = cov[0][l], c01 = cov[1][l], c02 = cov[2][l];
    const double c11 = cov[3][l], c12 = cov[4][l], c22 = cov[5][l];
    r.covariance << c00, c01, c02, c01, c11, c12, c02, c12, c22;
  }
}

// Mid2 on the kN pairs k..k+kN of columns `c` (whole-vector loads and stores, no gather/scatter).
template <typename V, typename M, typename I>
__attribute__((always_inline, target(PTZ_MID2_BLOCK_TARGET))) inline void PTZ_MID2_BLOCK_COLUMNS(
    const Mid2Columns& c, size_t k, const TriangulationOptions& options) {
  const auto load = [k](const double* column, V* v) { std::memcpy(v, column + k, sizeof(V)); };
  const auto store = [k](const V& v, double* column) { std::memcpy(column + k, &v, sizeof(V)); };
  Mid2LaneRays<V> in;
  PTZ_UNROLL
  for (int i = 0; i < 3; ++i) {
    load(c.a[i], &in.oa[i]);
    load(c.a[3 + i], &in.da[i]);
    load(c.b[i], &in.ob[i]);
    load(c.b[3 + i], &in.db[i]);
  }
  load(c.a[6], &in.sa);
  load(c.b[6], &in.sb);
  Mid2LaneResults<V> res;
  PTZ_MID2_COMPUTE<V, M>(in, options, &res);
  const I status = __builtin_convertvector(res.status, I);
  static_assert(sizeof(TriangulationStatus) == sizeof(int), "status column of ints");
  std::memcpy(c.status + k, &status, sizeof(I));
  PTZ_UNROLL
  for (int i = 0; i < 3; ++i) store(res.point[i], c.point[i]);
  PTZ_UNROLL
  for (int e = 0; e < 6; ++e) store(res.cov[e], c.covariance[e]);
  store(res.range, c.range_m);
  store(res.range_sigma, c.range_sigma_m);
  store(res.sin_parallax, c.sin_parallax);
  store(res.cos_parallax, c.cos_parallax);
}
