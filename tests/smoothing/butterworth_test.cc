#include "kinetrace/smoothing/butterworth.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <string>

#include "kinetrace/core/error.h"

namespace kt::smoothing {
namespace {

// Reference values printed by scipy 1.10.1 (numpy 1.24.2) with this script:
//   import numpy as np
//   from scipy import signal
//   fs = 100.0
//   i = np.arange(60); t = i / fs
//   y = np.sin(2*np.pi*1.3*t) + 0.5*np.cos(2*np.pi*7.1*t) + 0.1*t*t + 0.05*np.sin(0.7*i*i)
//   def fmt(v): return ", ".join(repr(float(x)) for x in v)
//   for order, fc, padlen, name in [(2, 6.0, None, "O2F6Scipy"), (2, 15.0, 6, "O2F15Matlab"),
//   (4, 6.0, None, "O4F6Scipy"), (4, 20.0, 12, "O4F20Matlab")]:
//       b, a = signal.butter(order, fc, fs=fs)
//       out = signal.filtfilt(b, a, y, padlen=padlen)
//       print(f"// {name}: b, a, zi, filtfilt")
//       print(f"const double k{name}B[] = {{{fmt(b)}}};")
//       print(f"const double k{name}A[] = {{{fmt(a)}}};")
//       print(f"const double k{name}Zi[] = {{{fmt(signal.lfilter_zi(b, a))}}};")
//       print(f"const double k{name}Y[] = {{{fmt(out)}}};")
//   b, a = signal.butter(2, 6.0, fs=fs)
//   for pt in ["even", "constant"]:
//       print(f"// padtype {pt}")
//       print(f"const double kO2F6{pt}[] = {{{fmt(signal.filtfilt(b, a, y, padtype=pt))}}};")
//   print(f"const double kO2F6NoPad[] = {{{fmt(signal.filtfilt(b, a, y, padtype=None))}}};")
//   print(f"const double kO2F6LFilter[] = {{{fmt(signal.lfilter(b, a, y,
//   zi=signal.lfilter_zi(b,a)*0.3)[0][:20])}}};") b8, a8 = signal.butter(8, 0.3*fs/2, fs=fs)
//   print(f"const double kO8B[] = {{{fmt(b8)}}};")
//   print(f"const double kO8A[] = {{{fmt(a8)}}};")
// O2F6Scipy: b, a, zi, filtfilt
const double kO2F6ScipyB[] = {0.027859766117136024, 0.05571953223427205, 0.027859766117136024};
const double kO2F6ScipyA[] = {1.0, -1.475480443592646, 0.5869195080611902};
const double kO2F6ScipyZi[] = {0.9721402338828633, -0.5590597419440538};
const double kO2F6ScipyY[] = {
    0.47420419650468165,   0.4065350397154887,   0.3435498018505358,   0.2903826342843528,
    0.25447514439414715,   0.24407938906975313,  0.26592063703752417,  0.32312387701356865,
    0.41401353276617586,   0.5318321521042814,   0.6653544353444252,   0.8004334135197855,
    0.9222869861175639,    1.0179893383935479,   1.0785440557945662,   1.1002385527811565,
    1.085291118896398,     1.0416050057972126,   0.9814075876092566,   0.9189996753902276,
    0.8680166703877124,    0.838661221925776,    0.8355926849376256,   0.8569573201712478,
    0.8946983291174652,    0.9361949405880613,   0.9668398674981622,   0.97297727273949,
    0.9448167234807352,    0.8785197862209108,   0.7767407733004921,   0.6479414956614837,
    0.5049543546276746,    0.3627719942686032,   0.23575006282155112,  0.1347228673329833,
    0.06478463761399461,   0.024496313608124327, 0.006398182643713763, -0.0016316119059866141,
    -0.014052411027622908, -0.04445724754074206, -0.10245027340109426, -0.19164496286081142,
    -0.30909059080696605,  -0.44596046901072317, -0.5892914785714003,  -0.7243892245335749,
    -0.8373890125093111,   -0.9176906466475839,  -0.9599343786666371,  -0.9649997611081929,
    -0.9397763295023969,   -0.8956365052265572,  -0.8459663800976615,  -0.8035666944082467,
    -0.7782132419193851,   -0.7745452713708489,  -0.7911444767340318,  -0.8214176208810642};
// O2F15Matlab: b, a, zi, filtfilt
const double kO2F15MatlabB[] = {0.13110643991662593, 0.26221287983325187, 0.13110643991662593};
const double kO2F15MatlabA[] = {1.0, -0.7477891782585034, 0.27221493792500717};
const double kO2F15MatlabZi[] = {0.868893560083374, -0.14110849800838124};
const double kO2F15MatlabY[] = {
    0.5008476720197186,   0.4968170432462826,   0.4440722166309651,   0.3318402791802206,
    0.19297671382834924,  0.07932152434654352,  0.032098801208642044, 0.06980767389047415,
    0.19292040908239455,  0.3890606543888597,   0.6326053934296042,   0.8866563524276951,
    1.1125545617815304,   1.2807043715315176,   1.372864745695353,    1.3782965540805938,
    1.296275939579723,    1.1422689993247437,   0.9468982425704696,   0.750641914507741,
    0.5964018992092721,   0.5178119708273466,   0.530948106382114,    0.6319970710655584,
    0.7966781758878342,   0.986196665644485,    1.1552860998154117,   1.2584310084505457,
    1.2652256072073147,   1.1724115849485877,   0.9940892327730296,   0.7500064698091873,
    0.4685801374221697,   0.1899550781533101,   -0.0403986445587441,  -0.18727668092340924,
    -0.23959491116522197, -0.20496627431021675, -0.09990605381597722, 0.043919747993481834,
    0.17613774479981478,  0.24536393263276657,  0.2212617025398556,   0.09993921937209202,
    -0.10276548722249332, -0.3581977392803713,  -0.6318241290196785,  -0.8891862671563359,
    -1.0965283235232575,  -1.2235777671258525,  -1.2525163239314865,  -1.1847372914693461,
    -1.0430788308364134,  -0.8644465011886431,  -0.6866495606267253,  -0.5478436174161498,
    -0.4866836821915538,  -0.5243105105063561,  -0.6482136917919324,  -0.8182581683949468};
// O4F6Scipy: b, a, zi, filtfilt
const double kO4F6ScipyB[] = {0.0008063598650371017, 0.003225439460148407, 0.00483815919022261,
                              0.003225439460148407, 0.0008063598650371017};
const double kO4F6ScipyA[] = {1.0, -3.017555238686489, 3.5071937247162053, -1.8475509441185773,
                              0.3708142159294547};
const double kO4F6ScipyZi[] = {0.9991936401349999, -2.021587038011749, 1.4807685275143632,
                               -0.3700078560644313};
const double kO4F6ScipyY[] = {
    0.4821660636185051,   0.38121839029102306,  0.2939428950574215,  0.23001615269016717,
    0.19713915782474167,  0.20022141173104566,  0.24072282377932216, 0.31628656681713857,
    0.420787186594378,    0.5448678995339521,   0.6769602304712702,  0.8046859383269772,
    0.9164559826916016,   1.0030240310682745,   1.0587378205123932,  1.0822662448515452,
    1.0766583332831743,   1.0486994316160287,   1.0076521975577277,  0.9635842631632016,
    0.925568145804383,    0.900073306793033,    0.8898447880509193,  0.8934790816041545,
    0.9057800275242299,   0.9188299772022205,   0.9235735335264625,  0.9116109432222247,
    0.8768564401481739,   0.8167428923811881,   0.732743520864563,   0.6301153307278221,
    0.5169188471156567,   0.40250603606626056,  0.29576921379957943, 0.2034902287293429,
    0.12911061845021302,  0.07216119063201164,  0.0284596507853205,  -0.008965513666229755,
    -0.04840828838389913, -0.09776542415732363, -0.1629033875470247, -0.24643189675190144,
    -0.3471182497250893,  -0.46004516128340006, -0.577467228464881,  -0.6901875809371616,
    -0.7891814594800858,  -0.8671532480549294,  -0.9197334915566994, -0.9460983401418543,
    -0.9489116710145079,  -0.9336269988151632,  -0.907313966139673,  -0.8772655422589055,
    -0.8496782544333574,  -0.8286721839667224,  -0.8158348413969383, -0.810349456595365};
// O4F20Matlab: b, a, zi, filtfilt
const double kO4F20MatlabB[] = {0.046582906636443676, 0.1863316265457747, 0.27949743981866204,
                                0.1863316265457747, 0.046582906636443676};
const double kO4F20MatlabA[] = {1.0, -0.7820951980233375, 0.6799785269162995, -0.18267569775303227,
                                0.030118875043169235};
const double kO4F20MatlabZi[] = {0.9534170933635561, -0.015009731205555921, 0.3854713558920813,
                                 0.016464031593274447};
const double kO4F20MatlabY[] = {
    0.49970639422510277,  0.5389742901712711,   0.4955243357682107,    0.35626717476824726,
    0.1820124192111903,   0.051350925291670235, 0.00784323376575382,   0.05513098495844685,
    0.18312529037625738,  0.3818174223691106,   0.6310918405078486,    0.892609945879681,
    1.1226325432259288,   1.2908938729897308,   1.3831865471850775,    1.3915985294789288,
    1.3123019847806512,   1.1548380576483692,   0.9492158345316978,    0.7412603893577893,
    0.5787640047603116,   0.4968793650461551,   0.5104639580501708,    0.6146025240215637,
    0.7876563035216696,   0.9916101513197657,   1.1736138271673227,    1.2801495207048132,
    1.2817436432165275,   1.1827758002394277,   1.0032273438873442,    0.7593762615684226,
    0.4712586447672097,   0.18028177569160225,  -0.058235171280856715, -0.20582628943618816,
    -0.25664149500809574, -0.22164336509116794, -0.11321054423790489,  0.042932440738042435,
    0.19330110215843807,  0.2739794844791584,   0.24619732736003974,   0.11172844703748919,
    -0.10094686625661078, -0.35812931833518713, -0.6310808935309389,   -0.8925248146885425,
    -1.1091494646482103,  -1.2438924376004494,  -1.2720669311117847,   -1.1974218892927784,
    -1.0498477241514723,  -0.8666115477499581,  -0.6811344468085134,   -0.5304885843320836,
    -0.45825503647206084, -0.49353358235548955, -0.6279199146739642,   -0.8185378796128467};
// padtype even
const double kO2F6even[] = {
    0.35281006065600773,   0.3416523784599216,   0.31906528254404065,  0.29233709804369973,
    0.2717293568503498,    0.26839053361632165,  0.2916644370393482,   0.3468396970440537,
    0.4338962758945527,    0.547249552513632,    0.6764330472519303,   0.807731054592192,
    0.9265524230083124,    1.0199999539181455,   1.0790073719506441,   1.0997422027637345,
    1.0842868268805192,    1.0404143102082828,   0.980239689272653,    0.9179744182843051,
    0.8671879853818238,    0.8380382496936472,   0.8351572134490884,   0.8566771588738019,
    0.8945368636645505,    0.9361174481513403,   0.9668173005759303,   0.9729882061327106,
    0.9448480584564373,    0.8785666577503036,   0.7768059385100528,   0.6480343129063519,
    0.5050893056500738,    0.36296656706216085,  0.23602171117976456,  0.13508470921887342,
    0.06523956855431051,   0.025029319825855052, 0.006966873985728003, -0.001107831411588054,
    -0.013703523478234735, -0.04447232871266609, -0.103082874549284,   -0.1932101091623413,
    -0.3119480632970647,   -0.45047788124400495, -0.5957799260113517,  -0.73300440911225,
    -0.8479923059253439,   -0.929668267781001,   -0.9719795313729824,  -0.9748730243032576,
    -0.9440744850758769,   -0.8896196335217593,  -0.8235170611020304,  -0.7573820385313766,
    -0.7003571576202662,   -0.6575096491814758,  -0.629575983088285,   -0.6146506976205058};
// padtype constant
const double kO2F6constant[] = {
    0.4135071285803448,    0.3740937090877052,   0.3313075421972883,   0.2913598661640263,
    0.26310225062224857,   0.25623496134303747,  0.27879253703843626,  0.33498178702881115,
    0.42395490433036415,   0.5395408523089564,   0.6708937412981772,   0.804082234055988,
    0.9244197045629375,    1.0189946461558463,   1.0787757138726053,   1.0999903777724456,
    1.0847889728884585,    1.0410096580027477,   0.9808236384409548,   0.9184870468372663,
    0.867602327884768,     0.8383497358097117,   0.8353749491933576,   0.8568172395225258,
    0.8946175963910088,    0.9361561943697018,   0.966828584037047,    0.9729827394361009,
    0.9448323909685866,    0.8785432219856072,   0.7767733559052722,   0.6479879042839174,
    0.5050218301388737,    0.36286928066538154,  0.23588588700065738,  0.13490378827592794,
    0.06501210308415223,   0.024762816716989454, 0.006682528314720744, -0.0013697216587873755,
    -0.013877967252928768, -0.04446478812670394, -0.10276657397518893, -0.19242753601157614,
    -0.31051932705201524,  -0.44821917512736414, -0.5925357022913763,  -0.7286968168229131,
    -0.8426906592173282,   -0.9236794572142929,  -0.9659569550198098,  -0.9699363927057251,
    -0.9419254072891364,   -0.892628069374158,   -0.8347417205998456,  -0.7804743664698115,
    -0.7392851997698257,   -0.7160274602761625,  -0.7103602299111587,  -0.7180341592507855};
const double kO2F6NoPad[] = {
    0.4135071318723541,    0.3740937108328143,    0.3313075409754257,   0.29135986011900067,
    0.2631022375072397,    0.2562349386722738,    0.2787925023909944,   0.33498173855392016,
    0.42395484150009294,   0.5395407769494824,    0.6708936588998957,   0.804082155309962,
    0.9244196469912612,    1.018994635592462,     1.0787757854081543,   1.099990575606538,
    1.0847893483484363,    1.0410102648146824,    0.9808245242168712,   0.9184882397318586,
    0.8676038175553509,    0.8383514482851131,    0.8353767161364695,   0.856818763776862,
    0.8946184177376258,    0.9361556621443095,    0.9668258466348085,   0.972976764582601,
    0.9448220345616677,    0.8785273666217163,    0.7767511418329005,   0.6479590739839636,
    0.5049872010779649,    0.3628313466695077,    0.23584952459004183,  0.13487700772143038,
    0.06500673305679604,   0.024794945797541323,  0.006772448408798755, -0.0011984098206813565,
    -0.013600506424711842, -0.044059151264202075, -0.10221956808222518, -0.19174352461038374,
    -0.30973175814973597,  -0.44740470039013563,  -0.5918300303233924,  -0.7283105109530125,
    -0.8429218411934544,   -0.924918827084599,    -0.9686787661164719,  -0.9746672103661299,
    -0.9491809470777784,   -0.9028076413995975,   -0.8479704845996741,  -0.7963866175041323,
    -0.7567483289963637,   -0.7328172491450304,   -0.7228148779525457,  -0.7207377680527319};
const double kO2F6LFilter[] = {
    0.305571953223427,   0.3267446668407077,  0.3619063226078134,  0.3954291482798998,
    0.4093971670831472,  0.3923983783356471,  0.34643715422119287, 0.285078648821575,
    0.22638978764503764, 0.18878971010292134, 0.1888691569377672,  0.23843866399027167,
    0.34018640793005156, 0.4859289547633254,  0.6582881097755428,  0.837467715027119,
    1.0026302404196383,  1.131843416176988,   1.208673986555218,   1.225119662743367};
const double kO8B[] = {0.0003584389449097547, 0.0028675115592780376, 0.010036290457473132,
                       0.020072580914946264,  0.02509072614368283,   0.020072580914946264,
                       0.010036290457473132,  0.0028675115592780376, 0.0003584389449097547};
const double kO8A[] = {1.0,
                       -3.1846395005750145,
                       5.182875452367112,
                       -5.216195177837504,
                       3.495496357770942,
                       -1.5729642723353712,
                       0.46074179130744036,
                       -0.07977993867340256,
                       0.0062256578726953265};

// sosfiltfilt references (scipy 1.10.1), same signal:
//   import numpy as np
//   from scipy import signal
//   fs = 100.0
//   i = np.arange(60); t = i / fs
//   y = np.sin(2*np.pi*1.3*t) + 0.5*np.cos(2*np.pi*7.1*t) + 0.1*t*t + 0.05*np.sin(0.7*i*i)
//   def fmt(v): return ", ".join(repr(float(x)) for x in v)
//   for order, fc in [(5, 6.0), (8, 4.0)]:
//       sos = signal.butter(order, fc, fs=fs, output='sos')
//       print(f"const double kSos{order}Y[] = {{{fmt(signal.sosfiltfilt(sos, y))}}};")
//       print(f"// sos: {sos.tolist()}")
const double kSos5Y[] = {
    0.485682149619586,    0.3797459601089834,   0.2882807971964403,   0.2219501932285971,
    0.18885146655025625,  0.1936501130515496,   0.23704952030206025,  0.315679223678735,
    0.42244706726850756,  0.5473462650631175,   0.6786440640514955,   0.804315369237912,
    0.9135350314911027,   0.9980182065125934,   1.053007100301667,    1.0777464044570446,
    1.0753638883950727,   1.052165872170001,    1.0164541817425243,   0.9770544229804925,
    0.9417990375309027,   0.9162211457169301,   0.9026822839095794,   0.9000829806048606,
    0.9042020995460618,   0.9085975829449192,   0.9058988821757289,   0.8892496483420737,
    0.8536322968059084,   0.7968294642749458,   0.7198469394615479,   0.6267250931619016,
    0.523781530638475,    0.4184346494337481,   0.31783586083113186,  0.22757273107833212,
    0.15068967217603027,  0.0872100746609276,   0.034246136099541066, -0.013330849696646063,
    -0.06179425330096586, -0.11725472609094573, -0.18439429873509097, -0.2654828433076828,
    -0.3598594160419062,  -0.4639684131781918,  -0.5719326989720872,  -0.676544366601494,
    -0.7704780705674089,  -0.8474957947357046,  -0.9034213513686481,  -0.936714825816241,
    -0.948560381975439,   -0.9424780883087743,  -0.9235618508401703,  -0.8975127489984452,
    -0.8696669928710797,  -0.8442053189935127,  -0.8236799138081118,  -0.8089181529035102};
const double kSos8Y[] = {
    0.4897479648649994,  0.4868028061132722,   0.4852367085183357,  0.48632350288331677,
    0.4912172714319263,  0.500880601234145,    0.5160235448388274,  0.5370570964511762,
    0.5640639357015098,  0.5967879638180419,   0.6346428594305668,  0.6767386159945499,
    0.7219238856826111,  0.7688410262234179,   0.8159900868224849,  0.8617976107538893,
    0.9046860824039636,  0.9431400868718335,   0.9757657402111259,  1.0013406311745945,
    1.0188523242213077,  1.0275243388834798,   1.026829375972328,   1.016490348547111,
    0.9964704490561597,  0.9669540113387937,   0.9283202889844692,  0.8811124644875813,
    0.8260042322495026,  0.7637661769251336,   0.6952339174416292,  0.6212796313011755,
    0.5427881417062437,  0.46063827194056456,  0.3756896790028669,  0.28877490399147626,
    0.20069595190993608, 0.11222436804945042,  0.02410353742944755, -0.0629481829855641,
    -0.1482348721541595, -0.23108221463821538, -0.3108393812994829, -0.38688420041138905,
    -0.4586317659139505, -0.5255461758732011,  -0.5871546648560825, -0.6430630329305661,
    -0.6929710192657653, -0.7366861473251874,  -0.7741345952789737, -0.8053678181077467,
    -0.8305639504234155, -0.8500234215898073,  -0.8641586777981446, -0.8734783844833535,
    -0.8785669314891639, -0.8800604414939659,  -0.8786207562902022, -0.8749090233878467};

// The 60-sample test signal of the scripts above.
Eigen::VectorXd TestSignal() {
  Eigen::VectorXd y(60);
  for (int i = 0; i < 60; ++i) {
    const double t = i / 100.0;
    y[i] = std::sin(2 * std::numbers::pi * 1.3 * t) +
           0.5 * std::cos(2 * std::numbers::pi * 7.1 * t) + 0.1 * t * t +
           0.05 * std::sin(0.7 * i * i);
  }
  return y;
}

template <size_t kN>
Eigen::VectorXd Vec(const double (&v)[kN]) {
  return Eigen::Map<const Eigen::VectorXd>(v, kN);
}

void ExpectNear(const Eigen::VectorXd& got, const Eigen::VectorXd& want, double tol) {
  ASSERT_EQ(got.size(), want.size());
  for (Eigen::Index i = 0; i < got.size(); ++i) EXPECT_NEAR(got[i], want[i], tol) << "index " << i;
}

TEST(Butterworth, DesignMatchesScipy) {
  ButterworthCoefficients c = DesignButterworth(2, 6.0, 100.0);
  ExpectNear(c.b, Vec(kO2F6ScipyB), 1e-14);
  ExpectNear(c.a, Vec(kO2F6ScipyA), 1e-14);
  c = DesignButterworth(2, 15.0, 100.0);
  ExpectNear(c.b, Vec(kO2F15MatlabB), 1e-14);
  ExpectNear(c.a, Vec(kO2F15MatlabA), 1e-14);
  c = DesignButterworth(4, 6.0, 100.0);
  ExpectNear(c.b, Vec(kO4F6ScipyB), 1e-14);
  ExpectNear(c.a, Vec(kO4F6ScipyA), 1e-14);
  c = DesignButterworth(4, 20.0, 100.0);
  ExpectNear(c.b, Vec(kO4F20MatlabB), 1e-14);
  ExpectNear(c.a, Vec(kO4F20MatlabA), 1e-14);
  c = DesignButterworth(8, 15.0, 100.0);
  ExpectNear(c.b, Vec(kO8B), 1e-14);
  ExpectNear(c.a, Vec(kO8A), 1e-13);
}

TEST(Butterworth, LFilterZiMatchesScipy) {
  ExpectNear(LFilterZi(Vec(kO2F6ScipyB), Vec(kO2F6ScipyA)), Vec(kO2F6ScipyZi), 1e-14);
  ExpectNear(LFilterZi(Vec(kO4F6ScipyB), Vec(kO4F6ScipyA)), Vec(kO4F6ScipyZi), 1e-13);
  ExpectNear(LFilterZi(Vec(kO4F20MatlabB), Vec(kO4F20MatlabA)), Vec(kO4F20MatlabZi), 1e-13);
}

TEST(Butterworth, LFilterMatchesScipy) {
  const Eigen::VectorXd b = Vec(kO2F6ScipyB), a = Vec(kO2F6ScipyA);
  const Eigen::VectorXd y = LFilter(b, a, TestSignal(), LFilterZi(b, a) * 0.3);
  ExpectNear(y.head(20), Vec(kO2F6LFilter), 1e-13);
  // Unnormalised a[0]: same filter.
  const Eigen::VectorXd y2 = LFilter(2.0 * b, 2.0 * a, TestSignal(), LFilterZi(b, a) * 0.3);
  ExpectNear(y2, y, 1e-14);
  // zf continues the filter: two halves equal one run.
  Eigen::VectorXd zf;
  const Eigen::VectorXd first = LFilter(b, a, TestSignal().head(30), LFilterZi(b, a) * 0.3, &zf);
  const Eigen::VectorXd second = LFilter(b, a, TestSignal().tail(30), zf);
  ExpectNear(first, y.head(30), 1e-15);
  ExpectNear(second, y.tail(30), 1e-14);
}

TEST(Butterworth, FiltFiltMatchesScipyBothPadLengthConventions) {
  const Eigen::VectorXd y = TestSignal();
  struct Case {
    int order;
    double fc;
    PadLength pad;
    Eigen::VectorXd want;
  };
  const Case cases[] = {{2, 6.0, PadLength::kScipy, Vec(kO2F6ScipyY)},
                        {2, 15.0, PadLength::kMatlab, Vec(kO2F15MatlabY)},
                        {4, 6.0, PadLength::kScipy, Vec(kO4F6ScipyY)},
                        {4, 20.0, PadLength::kMatlab, Vec(kO4F20MatlabY)}};
  for (const Case& c : cases) {
    SCOPED_TRACE("order " + std::to_string(c.order) + " fc " + std::to_string(c.fc));
    const ButterworthCoefficients co = DesignButterworth(c.order, c.fc, 100.0);
    ExpectNear(FiltFilt(co.b, co.a, y, Padding::kOdd, PadLengthSamples(c.pad, co.b, co.a)), c.want,
               1e-12);
    ButterworthOptions o;
    o.order = c.order;
    o.cutoff_hz = c.fc;
    o.pad_length = c.pad;
    ButterworthReport report;
    ExpectNear(ButterworthFilter(y, 100.0, o, &report).value, c.want, 1e-12);
    EXPECT_EQ(report.pad_samples, c.pad == PadLength::kScipy ? 3 * (c.order + 1) : 3 * c.order);
    EXPECT_EQ(report.extension_samples, 0);
    EXPECT_DOUBLE_EQ(report.design_cutoff_hz, c.fc);
  }
}

TEST(Butterworth, FiltFiltOtherPaddingsMatchScipy) {
  const Eigen::VectorXd y = TestSignal();
  const ButterworthCoefficients c = DesignButterworth(2, 6.0, 100.0);
  ExpectNear(FiltFilt(c.b, c.a, y, Padding::kEven), Vec(kO2F6even), 1e-12);
  ExpectNear(FiltFilt(c.b, c.a, y, Padding::kConstant), Vec(kO2F6constant), 1e-12);
  ExpectNear(FiltFilt(c.b, c.a, y, Padding::kNone), Vec(kO2F6NoPad), 1e-12);
}

TEST(Butterworth, ConstantSignalPassesUnchanged) {
  const Eigen::VectorXd y = Eigen::VectorXd::Constant(50, 3.25);
  // The transfer-function form loses digits for high orders at low cutoffs (order 6: ~1e-10).
  for (int order : {1, 2, 3, 4, 6}) {
    ButterworthOptions o;
    o.order = order;
    o.cutoff_hz = 4.0;
    o.derivatives = 2;
    const SmoothedSignal s = ButterworthFilter(y, 100.0, o);
    for (int i = 0; i < 50; ++i) EXPECT_NEAR(s.value[i], 3.25, order <= 4 ? 1e-11 : 1e-9) << order;
    EXPECT_LT(s.derivatives[0].cwiseAbs().maxCoeff(), 1e-6);
  }
}

TEST(Butterworth, GainAtCutoffWithAndWithoutCorrection) {
  const double fs = 200.0;
  for (int order : {1, 2, 4}) {
    // Uncorrected: each pass is −3 dB at the design cutoff, so the dual pass is exactly 1/2.
    const ButterworthCoefficients c = DesignButterworth(order, 10.0, fs);
    EXPECT_NEAR(DualPassGain(c, 10.0, fs), 0.5, 1e-12);
    EXPECT_NEAR(DualPassGain(c, 0.0, fs), 1.0, 1e-12);
    // Corrected: the design cutoff is higher and the combined −3 dB point is ≈ fc.
    const double design = DesignCutoffHz(10.0, fs, order, true);
    EXPECT_NEAR(design, 10.0 / std::pow(std::sqrt(2.0) - 1.0, 1.0 / (2 * order)), 1e-12);
    EXPECT_GT(design, 10.0);
    const ButterworthCoefficients cc = DesignButterworth(order, design, fs);
    EXPECT_NEAR(DualPassGain(cc, 10.0, fs), 1.0 / std::sqrt(2.0), 0.01) << order;
  }
  EXPECT_NEAR(DoublePassCorrection(2), 0.802, 5e-4);
}

TEST(Butterworth, UsageErrors) {
  const Eigen::VectorXd y = TestSignal();
  ButterworthOptions o;
  o.cutoff_hz = 50.0;  // = Nyquist at 100 Hz
  EXPECT_THROW(ButterworthFilter(y, 100.0, o), Error);
  o.cutoff_hz = 45.0;
  o.correct_double_pass = true;  // design cutoff 56 Hz > Nyquist
  EXPECT_THROW(ButterworthFilter(y, 100.0, o), Error);
  o.correct_double_pass = false;
  o.cutoff_hz = 0.0;
  EXPECT_THROW(ButterworthFilter(y, 100.0, o), Error);
  o.cutoff_hz = -1.0;
  EXPECT_THROW(ButterworthFilter(y, 100.0, o), Error);
  o.cutoff_hz = 5.0;
  o.order = 0;
  EXPECT_THROW(ButterworthFilter(y, 100.0, o), Error);
  o.order = 2;
  EXPECT_THROW(ButterworthFilter(y, 0.0, o), Error);
  try {
    ButterworthFilter(y.head(9), 100.0, o);  // scipy padlen 9 needs ≥ 10 samples
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), Error::Kind::kUsage);
    EXPECT_NE(std::string(e.what()).find("more than 9"), std::string::npos) << e.what();
  }
  EXPECT_NO_THROW(ButterworthFilter(y.head(10), 100.0, o));
  const ButterworthCoefficients c = DesignButterworth(2, 5.0, 100.0);
  try {
    FiltFilt(c.b, c.a, y.head(6), Padding::kOdd, 6);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), Error::Kind::kUsage);
    EXPECT_NE(std::string(e.what()).find("7 or more"), std::string::npos) << e.what();
  }
  EXPECT_THROW(LFilter(c.b, c.a, y, Eigen::VectorXd::Zero(3)), Error);
  EXPECT_THROW(LFilter(c.b, Eigen::VectorXd::Zero(3), y), Error);
}

TEST(Butterworth, PointSymmetricExtension) {
  Eigen::VectorXd y(6);
  y << 1, 2, 4, 7, 11, 16;
  const Eigen::VectorXd e = ExtendEnds(y, Extension::kPointSymmetric, 3);
  Eigen::VectorXd want(12);
  want << 2 - 7, 2 - 4, 2 - 2, 1, 2, 4, 7, 11, 16, 32 - 11, 32 - 7, 32 - 4;
  ExpectNear(e, want, 0.0);
  EXPECT_EQ(ExtensionSamples(20, 0.3), 3);
  EXPECT_EQ(ExtensionSamples(21, 0.3), 6);
  EXPECT_EQ(ExtensionSamples(142, 0.3), 43);
  EXPECT_THROW(ExtendEnds(y, Extension::kPointSymmetric, 6), Error);
}

TEST(Butterworth, PolynomialExtensionContinuesAPolynomial) {
  Eigen::VectorXd y(30);
  auto f = [](double i) { return 0.5 - 0.2 * i + 0.03 * i * i; };
  for (int i = 0; i < 30; ++i) y[i] = f(i);
  const Eigen::VectorXd e = ExtendEnds(y, Extension::kPolynomial, 8, 2, 10);
  ASSERT_EQ(e.size(), 46);
  for (int k = 0; k < 46; ++k) EXPECT_NEAR(e[k], f(k - 8), 1e-10) << k;
  EXPECT_THROW(ExtendEnds(y.head(2), Extension::kPolynomial, 3, 2, 10), Error);
}

// Accelerations of a slow sine whose acceleration vanishes at both ends (phase 0 … 2π; the
// point-symmetric extension is odd about each end sample, so it forces zero curvature there —
// the case it suits): differentiating before unpadding gives much better ends than
// differentiating the cut signal one-sidedly.
TEST(Butterworth, DifferentiateBeforeUnpaddingImprovesTheEnds) {
  const double fs = 100.0;
  const int n = 101;
  const double w = 2 * std::numbers::pi * 1.0;
  Eigen::VectorXd y(n);
  for (int i = 0; i < n; ++i) y[i] = std::sin(w * i / fs);
  ButterworthOptions o;
  o.cutoff_hz = 8.0;
  o.correct_double_pass = true;
  o.pad_length = PadLength::kMatlab;
  o.extension = Extension::kPointSymmetric;
  o.derivatives = 2;
  const SmoothedSignal before = ButterworthFilter(y, fs, o);
  o.differentiate_before_unpadding = false;
  const SmoothedSignal after = ButterworthFilter(y, fs, o);
  double err_before = 0.0, err_after = 0.0;
  for (int i : {0, 1, n - 2, n - 1}) {
    const double truth = -w * w * std::sin(w * i / fs);
    err_before = std::max(err_before, std::abs(before.derivatives[1][i] - truth));
    err_after = std::max(err_after, std::abs(after.derivatives[1][i] - truth));
  }
  std::printf("end acceleration error: before unpadding %g, after %g rad/s^2\n", err_before,
              err_after);
  EXPECT_LT(err_before, 0.05 * w * w);
  EXPECT_LT(err_before, 0.5 * err_after);
  // Inside, both are the same and close to the truth.
  for (int i = 20; i < n - 20; ++i) {
    const double truth = -w * w * std::sin(w * i / fs);
    EXPECT_NEAR(before.derivatives[1][i], truth, 0.01 * w * w) << i;
    EXPECT_NEAR(before.derivatives[0][i], w * std::cos(w * i / fs), 0.01 * w) << i;
  }
}

TEST(Butterworth, ReportGainCurve) {
  ButterworthOptions o;
  o.cutoff_hz = 10.0;
  ButterworthReport r;
  ButterworthFilter(TestSignal(), 100.0, o, &r);
  ASSERT_EQ(r.gain.x.size(), 257u);
  EXPECT_DOUBLE_EQ(r.gain.x.back(), 50.0);
  EXPECT_NEAR(r.gain.y.front(), 1.0, 1e-12);
  EXPECT_NEAR(r.gain.y.back(), 0.0, 1e-12);
  ExpectNear(r.coefficients.b, DesignButterworth(2, 10.0, 100.0).b, 0.0);
}

TEST(Butterworth, SecondOrderSectionsMatchScipySosFiltFilt) {
  const Eigen::VectorXd y = TestSignal();
  ExpectNear(SosFiltFilt(DesignButterworthSos(5, 6.0, 100.0), y), Vec(kSos5Y), 1e-12);
  ExpectNear(SosFiltFilt(DesignButterworthSos(8, 4.0, 100.0), y), Vec(kSos8Y), 1e-12);
  ButterworthOptions o;
  o.order = 8;
  o.cutoff_hz = 4.0;
  o.second_order_sections = true;
  ExpectNear(ButterworthFilter(y, 100.0, o).value, Vec(kSos8Y), 1e-12);
  // Same filter as the transfer function: the cascade's response equals b/a's.
  for (int order : {1, 2, 3, 4, 7}) {
    const SosMatrix sos = DesignButterworthSos(order, 12.0, 100.0);
    EXPECT_EQ(sos.rows(), (order + 1) / 2);
    const ButterworthCoefficients c = DesignButterworth(order, 12.0, 100.0);
    ExpectNear(SosFiltFilt(sos, y), FiltFilt(c.b, c.a, y), 1e-11);
  }
  // A steady state passes unchanged at a high order and a low cutoff, where b/a loses digits.
  const Eigen::VectorXd flat = Eigen::VectorXd::Constant(400, 1.5);
  ExpectNear(SosFiltFilt(DesignButterworthSos(10, 0.5, 100.0), flat), flat, 1e-12);
  EXPECT_THROW(SosFiltFilt(SosMatrix(0, 6), y), Error);
  EXPECT_THROW(SosFiltFilt(DesignButterworthSos(8, 4.0, 100.0), y.head(27)), Error);
  EXPECT_NO_THROW(SosFiltFilt(DesignButterworthSos(8, 4.0, 100.0), y.head(28)));
}

}  // namespace
}  // namespace kt::smoothing
