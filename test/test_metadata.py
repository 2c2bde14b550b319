"""Package metadata: one version, one maintainer, one license, in every file that has them."""
import os
import xml.etree.ElementTree as ElementTree

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _read(name):
    with open(os.path.join(ROOT, name), encoding='utf-8') as stream:
        return stream.read()


def test_package_xml_and_setup_py_agree():
    """Name, version, maintainer, e-mail and license match; url tags are present."""
    package = ElementTree.fromstring(_read('package.xml'))
    setup = _read('setup.py')
    maintainer = package.find('maintainer')
    for value in (package.findtext('name'), package.findtext('version'), maintainer.text,
                  maintainer.get('email'), package.findtext('license')):
        assert f"'{value}'" in setup, value
    assert maintainer.text == 'softarm_model project'
    assert {u.get('type') for u in package.findall('url')} == \
        {'website', 'repository', 'bugtracker'}
    readme = _read('README.md')
    assert maintainer.get('email') in readme and 'placeholder' in readme


def test_license_file_is_the_apache_2_text():
    """LICENSE holds the full Apache License 2.0, as package.xml declares."""
    text = _read('LICENSE')
    assert ElementTree.fromstring(_read('package.xml')).findtext('license') == 'Apache-2.0'
    assert 'Apache License' in text and 'Version 2.0, January 2004' in text
    assert 'END OF TERMS AND CONDITIONS' in text and len(text) > 10000


def test_changelog_has_the_current_version():
    """CHANGELOG.rst (catkin_pkg layout) starts with the package.xml version."""
    version = ElementTree.fromstring(_read('package.xml')).findtext('version')
    lines = _read('CHANGELOG.rst').splitlines()
    assert lines[1] == 'Changelog for package softarm_model'
    entries = [line for line in lines if line[:1].isdigit()]
    assert entries[0].startswith(f'{version} (')
