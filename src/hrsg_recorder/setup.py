from setuptools import find_packages, setup

package_name = "hrsg_recorder"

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
    description="The ROS side of hrsg_bags: the recorder node and bags written from rclpy "
                "messages.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["recorder = hrsg_recorder.recorder:main"]},
)
