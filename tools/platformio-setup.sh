#!/usr/bin/env bash
# platformio-setup.sh: PlatformIO for machines that cannot reach the PlatformIO registry. Installs
# PlatformIO Core from PyPI (pinned in tools/platformio-requirements.txt) into .tools/platformio/venv
# and lays out a PlatformIO core folder, .tools/platformio/core, from ../shared/vendor (the
# atmelavr and native platforms, Unity) and Debian's gcc-avr, avrdude and arduino-core-avr, so
# that pio finds every package installed and asks the registry nothing. .tools/platformio/bin/pio
# runs pio with that folder. Idempotent: when everything is in place it does nothing.
# With the real registry none of this is needed: `pip install platformio`, then `pio run`.
set -euo pipefail
script=$(realpath "$0")
cd "$(dirname "$script")/.."

root=$PWD/.tools/platformio
vendor=${CURLNAV_VENDOR:-$PWD/../shared/vendor}
requirements=tools/platformio-requirements.txt
# PlatformIO 6.1.18 runs SCons as its package tool-scons ~4.40801.0, i.e. SCons 4.8.1
# (platformio/dependencies.py); a new PlatformIO pin needs its own SCons here.
scons_version=4.8.1
scons_pkg_version=4.40801.0
avr_core=/usr/share/arduino/hardware/arduino/avr

fail() { echo "platformio-setup: $*" >&2; exit 1; }

for d in platformio/platform-atmelavr platformio/platform-native unity/src; do
    [ -d "$vendor/$d" ] || fail "$vendor/$d is missing: this set-up needs ../shared/vendor (the PlatformIO platforms and Unity for machines without the PlatformIO registry); with the registry, install PlatformIO (pip install platformio) and run pio directly"
done
[ -x /usr/bin/avr-gcc ] || fail "/usr/bin/avr-gcc is missing (install the Debian packages gcc-avr, binutils-avr and avr-libc)"
[ -d "$avr_core/cores/arduino" ] || fail "$avr_core is missing (install the Debian package arduino-core-avr)"
[ -x /usr/bin/avrdude ] && [ -f /etc/avrdude.conf ] || fail "avrdude is missing (install the Debian package avrdude)"

# Several test runs may start this at once: one builds, the others wait and find it done.
mkdir -p "$root"
exec 9>"$root/.setup.lock"
flock 9

# 1. PlatformIO Core in its own venv (its pins stay apart from the project's requirements.txt).
venv_stamp=$(cat "$requirements" | sha256sum | cut -c1-16)
if [ ! -x "$root/venv/bin/pio" ] || [ "$(cat "$root/venv/.stamp" 2>/dev/null)" != "$venv_stamp" ]; then
    echo "platformio-setup: installing $(grep -m1 '^platformio==' "$requirements") from PyPI into $root/venv"
    rm -rf "$root/venv"
    python3 -m venv "$root/venv"
    "$root/venv/bin/python" -m pip install -q --disable-pip-version-check -r "$requirements"
    echo "$venv_stamp" > "$root/venv/.stamp"
fi
pio_version=$("$root/venv/bin/python" -c 'import platformio; print(platformio.__version__)')

# 2. The core folder, built whole in a temporary folder and then moved into place. Its stamp
# covers this script, the PlatformIO version and the vendored files: a core folder another
# PlatformIO version last used would make pio "upgrade" it over the network.
core=$root/core
core_stamp=$({ cat "$script"; echo "$pio_version"; (cd "$vendor" && find platformio unity -type f | sort | xargs sha256sum); } \
             | sha256sum | cut -c1-16)
if [ "$(cat "$core/.curlnav-stamp" 2>/dev/null)" != "$core_stamp" ]; then
    echo "platformio-setup: laying out the PlatformIO core folder $core"
    tmp=$root/core.tmp.$$
    rm -rf "$tmp"
    mkdir -p "$tmp/platforms" "$tmp/packages"

    piopm() { # TYPE NAME VERSION OWNER REQUIREMENTS -> .piopm: pio takes the package as installed
        printf '{"type": "%s", "name": "%s", "version": "%s", "spec": {"owner": "%s", "id": null, "name": "%s", "requirements": %s, "uri": null}}\n' \
            "$1" "$2" "$3" "$4" "$2" "$5"
    }
    # The platforms: unchanged copies (writable, pio keeps its bytecode beside them).
    for p in atmelavr:5.2.0 native:1.2.1; do
        name=${p%%:*} version=${p#*:}
        cp -R "$vendor/platformio/platform-$name" "$tmp/platforms/$name"
        chmod -R u+w "$tmp/platforms/$name"
        grep -q "\"version\": \"$version\"" "$tmp/platforms/$name/platform.json" \
            || fail "$vendor/platformio/platform-$name is not version $version"
        piopm platform "$name" "$version" platformio null > "$tmp/platforms/$name/.piopm"
    done

    # tool-scons: the SCons package out of its PyPI wheel, and the scons.py pio runs.
    pkg=$tmp/packages/tool-scons
    mkdir -p "$pkg" "$root/wheels"
    [ -f "$root/wheels/SCons-$scons_version-py3-none-any.whl" ] || \
        "$root/venv/bin/python" -m pip download -q --disable-pip-version-check --no-deps \
            -d "$root/wheels" "SCons==$scons_version"
    "$root/venv/bin/python" - "$root/wheels/SCons-$scons_version-py3-none-any.whl" "$pkg" <<'EOF'
import sys, zipfile
with zipfile.ZipFile(sys.argv[1]) as wheel:
    wheel.extractall(sys.argv[2], [n for n in wheel.namelist() if n.startswith("SCons/")])
EOF
    cat > "$pkg/scons.py" <<'EOF'
# scons.py: runs the SCons package beside this file (laid out by tools/platformio-setup.sh).
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import SCons.Script  # noqa: E402

SCons.Script.main()
EOF
    echo "{\"name\": \"tool-scons\", \"version\": \"$scons_pkg_version\"}" > "$pkg/package.json"
    piopm tool tool-scons "$scons_pkg_version" platformio "\"~$scons_pkg_version\"" > "$pkg/.piopm"

    # toolchain-atmelavr: Debian's gcc-avr 5.4, binutils and avr-libc behind the names pio runs.
    pkg=$tmp/packages/toolchain-atmelavr
    mkdir -p "$pkg/bin"
    for tool in /usr/bin/avr-*; do ln -s "$tool" "$pkg/bin/$(basename "$tool")"; done
    echo '{"name": "toolchain-atmelavr", "version": "1.70300.0"}' > "$pkg/package.json"
    piopm tool toolchain-atmelavr 1.70300.0 platformio '"~1.70300.0"' > "$pkg/.piopm"

    # framework-arduino-avr: Debian's arduino-core-avr, entry by entry.
    pkg=$tmp/packages/framework-arduino-avr
    mkdir -p "$pkg"
    for entry in "$avr_core"/*; do ln -s "$entry" "$pkg/$(basename "$entry")"; done
    echo '{"name": "framework-arduino-avr", "version": "5.3.0"}' > "$pkg/package.json"
    piopm tool framework-arduino-avr 5.3.0 platformio '"~5.3.0"' > "$pkg/.piopm"

    # tool-avrdude, for pio run -t upload: Debian's avrdude and its configuration file.
    pkg=$tmp/packages/tool-avrdude
    mkdir -p "$pkg/bin"
    ln -s /usr/bin/avrdude "$pkg/bin/avrdude"
    ln -s /etc/avrdude.conf "$pkg/avrdude.conf"
    echo '{"name": "tool-avrdude", "version": "1.60300.0"}' > "$pkg/package.json"
    piopm tool tool-avrdude 1.60300.0 platformio '"~1.60300.0"' > "$pkg/.piopm"

    echo "$core_stamp" > "$tmp/.curlnav-stamp"
    rm -rf "$core"
    mv "$tmp" "$core"
fi

# 3. Unity where `pio test` installs throwtheswitch/Unity@^2.6.0 (the project's .pio/libdeps),
# its manifest without upstream's leading '#' comment lines (pio cannot parse them otherwise).
unity=$PWD/.pio/libdeps/native/Unity
unity_stamp=$( (cd "$vendor/unity" && find . -type f | sort | xargs sha256sum) | sha256sum | cut -c1-16)
if [ "$(cat "$unity/.curlnav-stamp" 2>/dev/null)" != "$unity_stamp" ]; then
    rm -rf "$unity"
    mkdir -p "$(dirname "$unity")"
    cp -R "$vendor/unity" "$unity.tmp.$$"
    chmod -R u+w "$unity.tmp.$$"
    grep -v '^#' "$vendor/unity/library.json" > "$unity.tmp.$$/library.json"
    unity_version=$("$root/venv/bin/python" -c 'import json, sys; print(json.load(open(sys.argv[1]))["version"])' \
                    "$unity.tmp.$$/library.json")
    # upstream's manifest of the v2.6.1 tag still says 2.6.0: the .piopm names the release
    printf '{"type": "library", "name": "Unity", "version": "2.6.1", "spec": {"owner": "throwtheswitch", "id": null, "name": "Unity", "requirements": "^2.6.0", "uri": null}}\n' \
        > "$unity.tmp.$$/.piopm"
    [ "${unity_version%.*}" = 2.6 ] || fail "$vendor/unity is Unity $unity_version, not 2.6"
    echo "$unity_stamp" > "$unity.tmp.$$/.curlnav-stamp"
    mv "$unity.tmp.$$" "$unity"
fi

# 4. The pio this project runs: that core folder, quiet and off the network.
wrapper="#!/bin/sh
# Written by tools/platformio-setup.sh: PlatformIO Core $pio_version with the offline core folder.
export PLATFORMIO_CORE_DIR='$core'
export PLATFORMIO_SETTING_ENABLE_TELEMETRY=no
export PLATFORMIO_SETTING_CHECK_PLATFORMIO_INTERVAL=36500
export PLATFORMIO_DISABLE_PROGRESSBAR=true
# Debian's gcc-avr 5.4 hides DECIMAL_DIG from C++, which the Arduino core's WString.cpp needs.
export PLATFORMIO_BUILD_FLAGS=\"-DDECIMAL_DIG=__DECIMAL_DIG__ \${PLATFORMIO_BUILD_FLAGS:-}\"
exec '$root/venv/bin/pio' \"\$@\""
mkdir -p "$root/bin"
if [ "$(cat "$root/bin/pio" 2>/dev/null)" != "$wrapper" ]; then
    printf '%s\n' "$wrapper" > "$root/bin/pio.tmp.$$"
    chmod +x "$root/bin/pio.tmp.$$"
    mv "$root/bin/pio.tmp.$$" "$root/bin/pio"
fi
