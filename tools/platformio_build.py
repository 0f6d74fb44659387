# platformio_build.py: PlatformIO pre-script (extra_scripts in platformio.ini) of every environment.
# - FW_BUILD_ID: the first 32 bits of a SHA-256 of the firmware sources, the same number as
#   mk/30-firmware.mk's (sources sorted by path, then headers), so `pio run` and `make firmware`
#   report one build id for one source tree.
# - [env:native]: writes the protocol vectors as C headers (vectors.h for the firmware suites,
#   cnp_vectors.h for the codec's) into the build folder, and gives each suite the sources it
#   tests: the firmware logic for tests/firmware/*, the codec alone for tests/protocol/* (whose
#   suites have no fake board to link the logic against).
import hashlib
import subprocess
import sys
from pathlib import Path

Import("env")  # noqa: F821 (SCons)

project = Path(env.subst("$PROJECT_DIR"))  # noqa: F821
src = project / "firmware" / "src"


def build_id() -> str:
    sources = sorted(str(p.relative_to(project)) for p in [*src.glob("*.c"), *src.glob("proto/*.c")])
    headers = sorted(str(p.relative_to(project)) for p in [*src.glob("*.h"), *src.glob("proto/*.h")])
    digest = hashlib.sha256(b"".join((project / p).read_bytes() for p in sources + headers))
    return "0x" + digest.hexdigest()[:8] + "UL"


FW_BUILD_ID = build_id()
env.Append(CPPDEFINES=[("FW_BUILD_ID", FW_BUILD_ID)])  # noqa: F821
print(f"FW_BUILD_ID={FW_BUILD_ID} ({env.subst('$PIOENV')})")  # noqa: F821

if env.subst("$PIOPLATFORM") == "native":  # noqa: F821
    generated = Path(env.subst("$BUILD_DIR")) / "generated"  # noqa: F821
    generated.mkdir(parents=True, exist_ok=True)
    for cmd in (
        [sys.executable, "tests/firmware/gen_vectors.py", "protocol/vectors", str(generated / "vectors.h")],
        [sys.executable, "tools/protogen.py", "--c-vectors", str(generated / "cnp_vectors.h")],
    ):
        done = subprocess.run(cmd, cwd=project, capture_output=True, text=True)
        if done.returncode != 0:
            sys.stderr.write(
                f"platformio_build.py: {' '.join(cmd[1:])} failed (it needs Python 3.11+, or"
                f" the tomli package, in {sys.executable}):\n{done.stderr}"
            )
            env.Exit(1)  # noqa: F821
    env.Append(CPPPATH=[str(generated)])  # noqa: F821

    suite = env.get("PIOTEST_RUNNING_NAME", "")  # noqa: F821
    if suite.startswith("protocol/"):
        env.Replace(SRC_FILTER=["+<src/proto/>"])  # noqa: F821
