"""ROS 2 security (SROS2) with the Fast DDS of the pip wheels: the evidence that it is absent.

There is no ``ros2 security`` CLI in the wheels, so :func:`make_keystore` builds an SROS2
keystore with openssl (a CA, an enclave's certificate and key, signed governance and
permissions that deny unauthenticated participants and encrypt everything). With
``ROS_SECURITY_ENABLE=true`` and that keystore, rcl finds the enclave, and then rmw_fastrtps
refuses to create the node: "This Fast DDS version doesn't have the security libraries"
(libfastrtps was built without ``HAVE_SECURITY``: it holds the "... but security is disabled"
strings of that build and none of the builtin plugin names). So security cannot be switched
on with these wheels; it fails closed. docs/reliability.md draws the consequences. If a
future build has the plugins, these tests fail, which is the cue to support enclaves for the
advisor channel.
"""
from __future__ import annotations

import glob
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

pytest.importorskip('rclpy')

from conftest import REPO

GOVERNANCE = """<?xml version="1.0" encoding="UTF-8"?>
<dds><domain_access_rules><domain_rule>
  <domains><id_range><min>0</min><max>232</max></id_range></domains>
  <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
  <enable_join_access_control>true</enable_join_access_control>
  <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
  <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
  <rtps_protection_kind>ENCRYPT</rtps_protection_kind>
  <topic_access_rules><topic_rule><topic_expression>*</topic_expression>
    <enable_discovery_protection>true</enable_discovery_protection>
    <enable_liveliness_protection>true</enable_liveliness_protection>
    <enable_read_access_control>true</enable_read_access_control>
    <enable_write_access_control>true</enable_write_access_control>
    <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
    <data_protection_kind>ENCRYPT</data_protection_kind>
  </topic_rule></topic_access_rules>
</domain_rule></domain_access_rules></dds>
"""

PERMISSIONS = """<?xml version="1.0" encoding="UTF-8"?>
<dds><permissions><grant name="{enclave}">
  <subject_name>CN={cn}</subject_name>
  <validity><not_before>2020-01-01T00:00:00</not_before>
    <not_after>2099-01-01T00:00:00</not_after></validity>
  <allow_rule><domains><id_range><min>0</min><max>232</max></id_range></domains>
    <publish><topics><topic>*</topic></topics></publish>
    <subscribe><topics><topic>*</topic></topics></subscribe></allow_rule>
  <default>DENY</default>
</grant></permissions></dds>
"""


def openssl(*args: str, cwd: Path) -> None:
    subprocess.run(['openssl', *args], cwd=cwd, check=True, capture_output=True)


def make_keystore(root: Path, enclave: str) -> Path:
    """An SROS2 keystore with one enclave (``/advisor``...), made with openssl only."""
    enc = root / 'enclaves' / enclave.strip('/')
    enc.mkdir(parents=True)
    cn = enclave.strip('/')
    openssl('req', '-x509', '-newkey', 'ec', '-pkeyopt', 'ec_paramgen_curve:prime256v1',
            '-nodes', '-keyout', 'ca.key.pem', '-out', 'ca.cert.pem', '-days', '2', '-subj',
            '/CN=ccrl_ros_test_ca', cwd=root)
    openssl('req', '-newkey', 'ec', '-pkeyopt', 'ec_paramgen_curve:prime256v1', '-nodes',
            '-keyout', str(enc / 'key.pem'), '-out', 'enclave.csr', '-subj', f'/CN={cn}',
            cwd=root)
    openssl('x509', '-req', '-in', 'enclave.csr', '-CA', 'ca.cert.pem', '-CAkey',
            'ca.key.pem', '-CAcreateserial', '-out', str(enc / 'cert.pem'), '-days', '2',
            cwd=root)
    for name in ('identity_ca.cert.pem', 'permissions_ca.cert.pem'):
        shutil.copy(root / 'ca.cert.pem', enc / name)
    (root / 'governance.xml').write_text(GOVERNANCE)
    (root / 'permissions.xml').write_text(PERMISSIONS.format(enclave=enclave, cn=cn))
    for doc, out in (('governance.xml', 'governance.p7s'),
                     ('permissions.xml', 'permissions.p7s')):
        openssl('smime', '-sign', '-in', doc, '-text', '-out', str(enc / out), '-signer',
                'ca.cert.pem', '-inkey', 'ca.key.pem', cwd=root)
    return root


def fastrtps_library() -> Path:
    import rclpy
    site = Path(rclpy.__file__).resolve().parents[1]
    found = sorted(glob.glob(str(site.parent.parent / 'libfastrtps.so.*'))) + sorted(
        glob.glob(str(site / '**' / 'libfastrtps.so*'), recursive=True))
    assert found, 'no libfastrtps next to rclpy'
    return Path(found[0])


def test_the_wheels_fast_dds_is_built_without_security():
    data = fastrtps_library().read_bytes()
    # Present only in the '#else' (no HAVE_SECURITY) branches of ParticipantProxyData.cpp:
    assert b'Received PID_IDENTITY_TOKEN but security is disabled' in data
    # The builtin plugins a secure build registers by these names:
    for plugin in (b'builtin.PKI-DH', b'builtin.AES-GCM-GMAC', b'builtin.Access-Permissions'):
        assert plugin not in data, plugin


TALKER = textwrap.dedent("""
    import sys, time, rclpy
    from std_msgs.msg import String
    rclpy.init(args=['talker', '--ros-args', '--enclave', '/advisor'])
    node = rclpy.create_node('talker')
    pub = node.create_publisher(String, 'secret', 10)
    end = time.monotonic() + 20
    while time.monotonic() < end:
        pub.publish(String(data='advice in clear'))
        rclpy.spin_once(node, timeout_sec=0.05)
""")


@pytest.mark.ros
@pytest.mark.skipif(shutil.which('openssl') is None, reason='needs openssl for the keystore')
@pytest.mark.parametrize('strategy', ['Enforce', 'Permissive'])
def test_a_node_with_its_enclave_cannot_start(tmp_path, ros_env, strategy):
    """rcl finds the enclave; rmw_fastrtps then refuses to create the participant, because
    this Fast DDS has no security libraries: security fails closed, never silently open."""
    keystore = make_keystore(tmp_path / 'keystore', '/advisor')
    env = dict(ros_env, ROS_SECURITY_ENABLE='true', ROS_SECURITY_STRATEGY=strategy,
               ROS_SECURITY_KEYSTORE=str(keystore))
    proc = subprocess.run([sys.executable, '-c', TALKER], env=env, cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0, out
    assert 'Found security directory' in out and 'enclaves/advisor' in out, out
    assert "This Fast DDS version doesn't have the security libraries" in out, out


@pytest.mark.ros
@pytest.mark.skipif(shutil.which('openssl') is None, reason='needs openssl for the keystore')
def test_enforce_without_the_enclave_is_refused(tmp_path, ros_env):
    """rcl's own check works: Enforce with no matching enclave refuses to start the node."""
    keystore = make_keystore(tmp_path / 'keystore', '/other')
    env = dict(ros_env, ROS_SECURITY_ENABLE='true', ROS_SECURITY_STRATEGY='Enforce',
               ROS_SECURITY_KEYSTORE=str(keystore))
    proc = subprocess.run([sys.executable, '-c', TALKER], env=env, cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0
    assert 'enclave' in (proc.stdout + proc.stderr).lower()
