from setuptools import find_packages, setup

package_name = "hrsg_historian"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(include=[package_name, package_name + ".*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hrsg-ftc maintainers",
    maintainer_email="maintainers@hrsg-ftc.dev",
    description="DCS historian CSV exports: the tag map, the reader (resampled Measurements) "
                "and its report (ROS-free).",
    license="Apache-2.0",
)
