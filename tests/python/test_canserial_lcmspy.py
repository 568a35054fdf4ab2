"""`make lcm-java` (mk/lcmspy.mk): the Java classes lcm-spy needs to name and
decode aidnav's channels.  Builds the jar with the real make rule, checks
with javap that every lcmtypes/*.lcm type has its class, and with a small
Java program (run on the JVM against the wheel's lcm.jar) that every
class's LCM_FINGERPRINT is the Python/C one and that its encoding decodes
in Python.  lcm-spy itself needs a display and is not started here."""
import glob
import os
import re
import shutil
import subprocess
import textwrap

import pytest

from canserial_util import REPO

import aidnav

pytestmark = pytest.mark.skipif(not (shutil.which("javac") and shutil.which("java") and shutil.which("javap")),
                                reason="no JDK (javac, java, javap): scripts/deps-apt.sh installs one")

JAR = os.path.join(REPO, "build", "java", "aidnav-lcmtypes.jar")
TYPES = sorted(os.path.splitext(os.path.basename(p))[0] for p in glob.glob(os.path.join(REPO, "lcmtypes", "*.lcm")))

CHECK = textwrap.dedent("""\
    import java.io.*;
    import java.lang.reflect.*;

    public class FingerprintCheck {
        public static void main(String[] args) throws Exception {
            for (String name : args) {
                Class<?> c = Class.forName(name);
                long fp = c.getField("LCM_FINGERPRINT").getLong(null);
                Object m = c.getConstructor().newInstance();
                Field f = c.getField("utime");
                f.setLong(m, 1780300800123456L);
                ByteArrayOutputStream bytes = new ByteArrayOutputStream();
                c.getMethod("encode", DataOutput.class).invoke(m, new DataOutputStream(bytes));
                StringBuilder hex = new StringBuilder();
                for (byte b : bytes.toByteArray()) hex.append(String.format("%02x", b));
                System.out.println(name + " " + String.format("%016x", fp) + " " + hex);
            }
        }
    }
    """)


def _lcm_jar():
    jars = glob.glob(os.path.join(REPO, ".venv", "lib", "python3*", "site-packages", "share", "java", "lcm.jar"))
    assert jars, "the pinned lcm wheel ships no lcm.jar"
    return jars[0]


@pytest.fixture(scope="module")
def jar():
    r = subprocess.run(["make", "-s", "-C", REPO, "lcm-java"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    return JAR


def test_every_type_has_its_class_in_the_jar(jar):
    assert len(TYPES) >= 11
    r = subprocess.run(["javap", "-cp", jar, "-public"] + [f"aidnav.{t}" for t in TYPES],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    for t in TYPES:
        assert re.search(rf"public final class aidnav\.{t} implements lcm\.lcm\.LCMEncodable", r.stdout), t
        block = r.stdout.split(f"class aidnav.{t} ")[1].split("\n}")[0]
        assert "public static final long LCM_FINGERPRINT;" in block, t


def test_java_fingerprints_and_encodings_are_the_python_ones(jar, tmp_path):
    lcm_jar = _lcm_jar()
    (tmp_path / "FingerprintCheck.java").write_text(CHECK)
    subprocess.run(["javac", "-d", str(tmp_path), str(tmp_path / "FingerprintCheck.java")], check=True, timeout=120)
    r = subprocess.run(["java", "-cp", os.pathsep.join([str(tmp_path), jar, lcm_jar]), "FingerprintCheck"]
                       + [f"aidnav.{t}" for t in TYPES], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    rows = [l.split() for l in r.stdout.splitlines()]
    assert [row[0] for row in rows] == [f"aidnav.{t}" for t in TYPES]
    for name, fp, hexdata in rows:
        typ = getattr(aidnav, name.split(".")[1])
        assert fp == typ._get_packed_fingerprint().hex(), name
        m = typ.decode(bytes.fromhex(hexdata))       # the Java encoding reads in Python
        assert m.utime == 1780300800123456, name
    # the two heading types are told apart by lcm-spy (fingerprint -> class)
    fps = {row[0]: row[1] for row in rows}
    assert fps["aidnav.heading_t"] != fps["aidnav.vessel_heading_t"]
    assert len(set(fps.values())) == len(fps)
