from setuptools import find_packages, setup

package_name = "hrsg_bags"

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
    description="rosbag2 MCAP bags: writer, readers, recovery, provenance (no rclpy).",
    license="Apache-2.0",
)
