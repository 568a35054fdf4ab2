"""Parsers for the serial telegrams of the vehicle and the survey vessel.

Each parser takes one received record (a text line without its line end,
or the bytes of a binary record) and returns a `Rec` (kind + fields, SI
units, body axes x forward / y starboard / z down, angles in radians) or
raises `BadRecord` with a one-line reason.  NMEA goes through pynmea2
(HiPAP $PSIMSSB registered with it below); the fixed-column and binary
formats are parsed as their manuals lay them out.

  kind        source                       fields
  GGA         NMEA $--GGA                  tod_s, lat_deg, lon_deg, height_m, quality, sats, hdop, diff_age_s
  HDT         NMEA $--HDT                  true_rad
  HDG         NMEA $--HDG                  sensor_rad, magnetic_rad (+deviation), true_rad (+variation) or None
  PSXN23      Seatex $PSXN,23              roll_rad, pitch_rad (Euler), true_rad, heave_m (down)
  PSIMSSB     Kongsberg HiPAP/APOS         tod_s, tp_code, status_ok, error_code, coord, orient, filter, x, y, depth_m, accuracy_m
                                           (x, y: m for C and U, rad (latitude, longitude) for R)
  ZDA         NMEA $--ZDA                  utime (UTC date and time of day), tod_s
  PD6_TS      RDI PD6 :TS                  utime (instrument clock), salinity, temperature, depth_m, sound_speed
  PD6_BI      RDI PD6 :BI (instrument)     vel (X, Y, Z up, m/s, vehicle over ground), error_m_s, ok
  PD6_BS      RDI PD6 :BS (ship)           vel_body (fwd, stbd, down, m/s), ok
  PD6_OTHER   RDI PD6 :SA :WI :WS :WE :WD :BE :BD (not used)
  PD0         RDI PD0 binary ensemble      frame ('ship'/'instrument'/...), vel (as PD6: vehicle over ground), ok, utime (RTC) or None
  TSS1        TSS1 / TSS 335B              roll_rad (Euler), pitch_rad, heave_m (down), valid, status
  EM3000      Kongsberg EM3000 binary      roll_rad (Euler), pitch_rad, heave_m (down), true_rad, valid
  DIGIQUARTZ  Paroscientific *0001<value>  value (in the unit the transmitter is set to)
"""
import calendar
import math
import re
import struct
import time

import pynmea2
from pynmea2 import nmea


class BadRecord(ValueError):
    """A record that cannot be used; its message is always one line (control
    characters of the input it quotes are escaped: the fuzzer found a GGA
    whose quoted coordinate held a newline)."""

    def __init__(self, msg=""):
        super().__init__("".join(c if c.isprintable() else repr(c)[1:-1] for c in str(msg)))


class Rec(dict):
    def __init__(self, kind, **fields):
        super().__init__(fields)
        self.kind = kind

    def __getattr__(self, k):
        try:
            return self[k]
        except KeyError:
            raise AttributeError(k) from None


# --- HiPAP / APOS $PSIMSSB, registered with pynmea2 -------------------------
class SIM(nmea.ProprietarySentence):
    """Kongsberg Simrad proprietary sentences ($PSIM...)."""
    sentence_types = {}

    def __new__(_cls, manufacturer, data):
        cls = _cls.sentence_types.get(manufacturer + data[0], _cls)
        return super(SIM, cls).__new__(cls)


class SIMSSB(SIM):
    """$PSIMSSB,hhmmss.ss,tp,A/V,err,C/P/U/R,H/N/E,M/F/P,x,y,depth,acc,add_type,add1,add2"""
    fields = (
        ("Subtype", "subtype"),
        ("UTC time of the position, hhmmss.ss", "timestamp"),
        ("Transponder code", "tp_code"),
        ("Status A = ok, V = not ok", "status"),
        ("Error code", "error_code"),
        ("Coordinate system C/P/U/R", "coord"),
        ("Orientation H/N/E", "orient"),
        ("Filter M/F/P", "filter"),
        ("First coordinate", "x"),
        ("Second coordinate", "y"),
        ("Depth, m", "depth"),
        ("Expected accuracy, m", "accuracy"),
        ("Additional info type", "add_type"),
        ("Additional 1", "add1"),
        ("Additional 2", "add2"),
    )


def _tod(s):
    """hhmmss.ss -> seconds of the day."""
    if not re.fullmatch(r"\d{6}(\.\d+)?", s or ""):
        raise BadRecord(f"bad time of day {s!r}")
    return int(s[0:2]) * 3600 + int(s[2:4]) * 60 + float(s[4:])


def _f(x, what):
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise BadRecord(f"bad {what} {x!r}") from None
    if not math.isfinite(v):
        raise BadRecord(f"{what} not finite")
    return v


def _opt(x):
    try:
        return float(x) if x not in (None, "") else None
    except ValueError:
        return None


def nmea_checksum(line):
    """XOR of the characters between '$' (or '!') and '*', as two hex digits
    (pynmea2's own message printed Python's formatting of its value)."""
    body = line.strip().lstrip("$!").split("*", 1)[0]
    c = 0
    for ch in body.encode("latin-1", "replace"):
        c ^= ch
    return f"{c:02X}"


def nmea_stated(line):
    return line.strip().rsplit("*", 1)[-1][:2].upper()


def parse_nmea(line, require_checksum=True):
    if require_checksum and not re.search(r"\*[0-9A-Fa-f]{2}\s*$", line):
        raise BadRecord("NMEA sentence without checksum (truncated?)")
    try:
        s = pynmea2.parse(line)
    except pynmea2.ChecksumError:
        raise BadRecord(f"bad NMEA checksum: the sentence says *{nmea_stated(line)}, "
                        f"its characters give *{nmea_checksum(line)}") from None
    except pynmea2.SentenceTypeError:
        return Rec("NMEA_OTHER", sentence=line[1:6])
    except pynmea2.ParseError as e:
        raise BadRecord(f"garbled NMEA ({e.args[0][0]})") from None
    except (IndexError, KeyError, TypeError, ValueError, AttributeError) as e:
        # pynmea2's sentence classes index their fields without checking the
        # count (the fuzzer: "$PSXN.3B" raised IndexError in its SXN class)
        raise BadRecord(f"garbled NMEA: pynmea2 failed on it ({type(e).__name__}: {e})") from None
    t = getattr(s, "sentence_type", None)
    try:
        if isinstance(s, SIMSSB):
            return _ssb(s)
        if type(s).__name__ == "SXN23":
            return Rec("PSXN23", roll_rad=math.radians(_f(s.roll, "roll")),
                       pitch_rad=math.radians(_f(s.pitch, "pitch")),
                       true_rad=math.radians(_f(s.head, "heading")) % (2 * math.pi),
                       heave_m=_f(s.heave, "heave"))
        if t == "GGA":
            if not s.lat or not s.lon:
                raise BadRecord("GGA without position")
            lat = _f(s.latitude, "latitude")
            lon = _f(s.longitude, "longitude")
            alt = _opt(s.altitude)
            sep = _opt(s.geo_sep) or 0.0
            return Rec("GGA", tod_s=_tod(s.data[0]), lat_deg=lat, lon_deg=lon,
                       height_m=(alt + sep) if alt is not None else float("nan"),
                       quality=int(s.gps_qual or 0), sats=int(s.num_sats) if s.num_sats else -1,
                       hdop=_opt(s.horizontal_dil) or -1.0,
                       diff_age_s=_opt(s.age_gps_data) if _opt(s.age_gps_data) is not None else -1.0)
        if t == "ZDA":
            return _zda(s)
        if t == "HDT":
            return Rec("HDT", true_rad=math.radians(_f(s.heading, "heading")) % (2 * math.pi))
        if t == "HDG":
            h = _f(s.heading, "heading")
            dev = _opt(s.deviation) or 0.0
            if s.dev_dir == "W":
                dev = -dev
            var = _opt(s.variation)
            if var is not None and s.var_dir == "W":
                var = -var
            mag = h + dev
            return Rec("HDG", sensor_rad=math.radians(h) % (2 * math.pi),
                       magnetic_rad=math.radians(mag) % (2 * math.pi),
                       true_rad=(math.radians(mag + var) % (2 * math.pi)) if var is not None else None)
    except BadRecord:
        raise
    except (ValueError, TypeError, AttributeError, IndexError) as e:
        raise BadRecord(f"garbled {t or 'NMEA'} ({e})") from None
    return Rec("NMEA_OTHER", sentence=line[1:6])


def _zda(s):
    """$--ZDA,hhmmss.ss,dd,mm,yyyy,zh,zm: the UTC date of the time of day
    (the local zone fields do not change UTC and are not used)."""
    tod = _tod(s.data[0])
    try:
        d, mo, y = int(s.day), int(s.month), int(s.year)
    except (TypeError, ValueError):
        raise BadRecord(f"ZDA date {s.day!r}.{s.month!r}.{s.year!r} is not numeric") from None
    if not (1980 <= y <= 2100 and 1 <= mo <= 12 and 1 <= d <= 31) or tod >= 86400:
        raise BadRecord(f"ZDA date {y:04d}-{mo:02d}-{d:02d} {s.data[0]} out of range")
    try:
        day0 = calendar.timegm((y, mo, d, 0, 0, 0))
    except (ValueError, OverflowError):
        raise BadRecord(f"ZDA date {y:04d}-{mo:02d}-{d:02d} does not exist") from None
    if time.gmtime(day0).tm_mday != d:
        raise BadRecord(f"ZDA date {y:04d}-{mo:02d}-{d:02d} does not exist")
    return Rec("ZDA", utime=day0 * 1_000_000 + int(round(tod * 1e6)), tod_s=tod)


def _ssb(s):
    if len(s.data) < 12:
        raise BadRecord(f"PSIMSSB has {len(s.data)} fields, needs at least 12")
    if s.status not in ("A", "V"):
        raise BadRecord(f"PSIMSSB status {s.status!r} (A or V)")
    ok = s.status == "A"
    err = s.error_code.strip() if s.error_code else ""
    try:
        code = int(err, 16) if err else 0
    except ValueError:
        code = -1
    rec = Rec("PSIMSSB", tod_s=_tod(s.timestamp), tp_code=s.tp_code, status_ok=ok,
              error_code=code, coord=s.coord, orient=s.orient, filter=s.filter,
              x=float("nan"), y=float("nan"), depth_m=float("nan"), accuracy_m=-1.0)
    if ok:
        if s.coord not in ("C", "P", "U", "R") or s.orient not in ("H", "N", "E"):
            raise BadRecord(f"PSIMSSB coordinate system {s.coord!r}/{s.orient!r}")
        rec["x"] = _f(s.x, "x")
        rec["y"] = _f(s.y, "y")
        rec["depth_m"] = _f(s.depth, "depth")
        rec["accuracy_m"] = _opt(s.accuracy) if _opt(s.accuracy) is not None else -1.0
    return rec


# --- RDI PD6 (ASCII, no checksum) -------------------------------------------
_PD6_BAD = -32768


def parse_pd6(line):
    parts = line.strip().split(",")
    tag = parts[0]
    try:
        if tag == ":TS":
            ts = parts[1]
            if not re.fullmatch(r"\d{14}", ts):
                raise BadRecord(f":TS time {ts!r}")
            y, mo, d, h, mi, sec, hh = (int(ts[i:i + 2]) for i in range(0, 14, 2))
            utime = (calendar.timegm((2000 + y, mo, d, h, mi, sec)) * 1_000_000 + hh * 10_000)
            return Rec("PD6_TS", utime=utime, salinity=float(parts[2]), temperature=float(parts[3]),
                       depth_m=float(parts[4]), sound_speed=float(parts[5]))
        if tag == ":BI":
            if len(parts) != 6 or parts[5] not in ("A", "V"):
                raise BadRecord(":BI needs X,Y,Z,E,status")
            raw = [int(p) for p in parts[1:5]]
            ok = parts[5] == "A" and _PD6_BAD not in raw[:3]
            return Rec("PD6_BI", vel=[r / 1000.0 for r in raw[:3]], error_m_s=raw[3] / 1000.0, ok=ok)
        if tag == ":BS":
            if len(parts) != 5 or parts[4] not in ("A", "V"):
                raise BadRecord(":BS needs T,L,N,status")
            t, l, n = (int(p) for p in parts[1:4])
            ok = parts[4] == "A" and _PD6_BAD not in (t, l, n)
            # ship frame: T + port->stbd, L + aft->fwd, N + bottom->top (up)
            return Rec("PD6_BS", vel_body=[l / 1000.0, t / 1000.0, -n / 1000.0], ok=ok)
        if tag in (":SA", ":WI", ":WS", ":WE", ":WD", ":BE", ":BD"):
            return Rec("PD6_OTHER", tag=tag)
    except (ValueError, IndexError) as e:
        raise BadRecord(f"garbled PD6 {tag} ({e})") from None
    raise BadRecord(f"unknown PD6 record {tag!r}")


# --- TSS1 (fixed columns) ----------------------------------------------------
_TSS_STATUS = "UuGgHhFf"


def tss_roll_to_euler(roll_tss, pitch):
    """TSS/EM3000 roll is asin(sin(roll) cos(pitch)); invert for Euler roll."""
    s = math.sin(roll_tss) / math.cos(pitch)
    if abs(s) > 1.0:
        raise BadRecord("roll/pitch inconsistent (|sin roll| > 1)")
    return math.asin(s)


def parse_tss1(line):
    """:XXAAAA MHHHHQMRRRR MPPPP  (25 characters + CR LF = 27 bytes)."""
    s = line.rstrip("\r\n")
    if len(s) != 25 or s[0] != ":" or s[7] != " " or s[19] != " ":
        raise BadRecord(f"TSS1 record must be 25 characters in fixed columns (got {len(s)})")
    try:
        int(s[1:3], 16)
        int(s[3:7], 16)
        if s[8] not in " -" or s[14] not in " -" or s[20] not in " -":
            raise ValueError("sign column")
        heave_cm = int(s[9:13]) * (-1 if s[8] == "-" else 1)
        roll = int(s[15:19]) * (-1 if s[14] == "-" else 1) / 100.0
        pitch = int(s[21:25]) * (-1 if s[20] == "-" else 1) / 100.0
    except ValueError as e:
        raise BadRecord(f"garbled TSS1 ({e})") from None
    q = s[13]
    if q not in _TSS_STATUS:
        raise BadRecord(f"TSS1 status {q!r}")
    pitch_r = math.radians(pitch)
    return Rec("TSS1", roll_rad=tss_roll_to_euler(math.radians(roll), pitch_r), pitch_rad=pitch_r,
               heave_m=-heave_cm / 100.0, valid=q.isupper(), status=q)


# --- Kongsberg EM3000 binary attitude (10 bytes) -------------------------------
def parse_em3000(b):
    if len(b) != 10:
        raise BadRecord(f"EM3000 record has {len(b)} bytes, needs 10")
    status, sync = b[0], b[1]
    if sync != 0x90:
        raise BadRecord(f"EM3000 sync byte 0x{sync:02X}, expected 0x90")
    roll, pitch, heave = struct.unpack_from("<hhh", b, 2)
    (heading,) = struct.unpack_from("<H", b, 8)
    if heading > 35999:
        raise BadRecord(f"EM3000 heading {heading} > 35999")
    pitch_r = math.radians(pitch / 100.0)
    return Rec("EM3000", roll_rad=tss_roll_to_euler(math.radians(roll / 100.0), pitch_r),
               pitch_rad=pitch_r, heave_m=-heave / 100.0,
               true_rad=math.radians(heading / 100.0), valid=0x90 <= status <= 0x99)


# --- RDI PD0 binary ensemble (bottom track) -------------------------------------
_FRAMES = {0: "beam", 1: "instrument", 2: "ship", 3: "earth"}


def parse_pd0(b):
    if b[:2] != b"\x7f\x7f":
        raise BadRecord("PD0 ensemble must start with 7F 7F")
    if len(b) < 8:
        raise BadRecord(f"PD0 ensemble truncated ({len(b)} bytes)")
    (nbytes,) = struct.unpack_from("<H", b, 2)
    if len(b) != nbytes + 2:
        raise BadRecord(f"PD0 ensemble is {len(b)} bytes, header says {nbytes} + 2 checksum")
    (cks,) = struct.unpack_from("<H", b, nbytes)
    if sum(b[:nbytes]) & 0xFFFF != cks:
        raise BadRecord(f"bad PD0 checksum ({sum(b[:nbytes]) & 0xFFFF:04X} != {cks:04X})")
    ntypes = b[5]
    offsets = struct.unpack_from(f"<{ntypes}H", b, 6)
    blocks = {}
    for off in offsets:
        if off + 2 > nbytes:
            raise BadRecord(f"PD0 data type offset {off} beyond the ensemble")
        (tid,) = struct.unpack_from("<H", b, off)
        blocks[tid] = off
    if 0x0000 not in blocks or 0x0600 not in blocks:
        raise BadRecord("PD0 ensemble without fixed leader or bottom track")
    ex = b[blocks[0x0000] + 25]
    frame = _FRAMES[(ex >> 3) & 3]
    v = struct.unpack_from("<4h", b, blocks[0x0600] + 24)
    ok = -32768 not in v[:3]
    utime = None
    if 0x0080 in blocks:
        o = blocks[0x0080]
        yy, mo, dd, hh, mi, ss, hs = b[o + 4:o + 11]
        try:
            utime = calendar.timegm((2000 + yy, mo, dd, hh, mi, ss)) * 1_000_000 + hs * 10_000
        except (ValueError, OverflowError):
            utime = None
    # PD0 bottom track is the velocity of the bottom relative to the
    # instrument: the opposite sign of PD6 (vehicle over ground).
    vel = [-x / 1000.0 for x in v[:3]] if ok else [float("nan")] * 3
    return Rec("PD0", frame=frame, vel=vel, ok=ok, utime=utime)


# --- Paroscientific Digiquartz ----------------------------------------------------
def parse_digiquartz(line):
    m = re.fullmatch(r"\*(\d{2})(\d{2})([-+]?\d+(\.\d*)?)", line.strip())
    if not m:
        raise BadRecord("Digiquartz record must be *DDSS<value>")
    return Rec("DIGIQUARTZ", dest=m.group(1), source=m.group(2), value=float(m.group(3)))


def parse_text(line, require_checksum=True):
    """Dispatch one text record by its first characters."""
    s = line.strip()
    if not s:
        raise BadRecord("empty record")
    if s[0] in "$!":
        return parse_nmea(s, require_checksum)
    if s.startswith("*"):
        return parse_digiquartz(s)
    if s.startswith(":"):
        if re.match(r":[A-Z]{2},", s):
            return parse_pd6(s)
        return parse_tss1(line.rstrip("\r\n"))
    raise BadRecord(f"unrecognised record starting {s[:8]!r}")


def parse_binary(b):
    if len(b) >= 2 and b[0] == 0x7F and b[1] == 0x7F:
        return parse_pd0(b)
    if len(b) == 10 and b[1] == 0x90:
        return parse_em3000(b)
    raise BadRecord(f"unrecognised binary record ({len(b)} bytes, starts {b[:2].hex()})")


# --- writers used by the simulator's dumps and the tests --------------------------
def nmea_sentence(body):
    """'GPGGA,...' -> '$GPGGA,...*hh' with the XOR checksum."""
    return "$%s*%02X" % (body, nmea.NMEASentence.checksum(body))


def euler_roll_to_tss(roll, pitch):
    return math.asin(math.sin(roll) * math.cos(pitch))


def tss1_line(roll_rad, pitch_rad, heave_m_down, status="F", hacc=0, vacc=0):
    r = round(math.degrees(euler_roll_to_tss(roll_rad, pitch_rad)) * 100)
    p = round(math.degrees(pitch_rad) * 100)
    h = round(-heave_m_down * 100)
    sign = lambda v: "-" if v < 0 else " "
    return f":{hacc & 0xFF:02X}{vacc & 0xFFFF:04X} {sign(h)}{abs(h):04d}{status}{sign(r)}{abs(r):04d} {sign(p)}{abs(p):04d}"


def em3000_record(roll_rad, pitch_rad, heave_m_down, heading_rad, status=0x90):
    r = round(math.degrees(euler_roll_to_tss(roll_rad, pitch_rad)) * 100)
    p = round(math.degrees(pitch_rad) * 100)
    h = round(-heave_m_down * 100)
    hd = round(math.degrees(heading_rad % (2 * math.pi)) * 100) % 36000
    return bytes([status, 0x90]) + struct.pack("<hhhH", r, p, h, hd)


def pd0_ensemble(vel_vehicle_ship, frame="ship", utime=None, ensemble=1):
    """A minimal PD0 ensemble (fixed leader, variable leader, bottom track)
    carrying the vehicle velocity over ground (stbd, fwd, up in m/s, or
    None for no lock), written with PD0's sign (bottom relative to ADCP)."""
    fixed = bytearray(59)
    struct.pack_into("<H", fixed, 0, 0x0000)
    fixed[8] = 4
    fixed[25] = ({v: k for k, v in _FRAMES.items()}[frame] << 3) | 0x07
    var = bytearray(65)
    struct.pack_into("<HH", var, 0, 0x0080, ensemble & 0xFFFF)
    if utime is not None:
        import time as _t
        tm = _t.gmtime(utime // 1_000_000)
        var[4:11] = bytes([tm.tm_year - 2000, tm.tm_mon, tm.tm_mday, tm.tm_hour, tm.tm_min,
                           tm.tm_sec, (utime % 1_000_000) // 10_000])
    bt = bytearray(85)
    struct.pack_into("<H", bt, 0, 0x0600)
    if vel_vehicle_ship is None:
        v = (-32768, -32768, -32768, -32768)
    else:
        v = tuple(-round(x * 1000) for x in vel_vehicle_ship) + (0,)
    struct.pack_into("<4h", bt, 24, *v)
    hdr_len = 6 + 2 * 3
    offs = [hdr_len, hdr_len + len(fixed), hdr_len + len(fixed) + len(var)]
    body = bytearray(b"\x7f\x7f\x00\x00\x00\x03") + struct.pack("<3H", *offs) + fixed + var + bt
    struct.pack_into("<H", body, 2, len(body))
    return bytes(body) + struct.pack("<H", sum(body) & 0xFFFF)
