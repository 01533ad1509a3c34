from setuptools import find_packages, setup

package_name = "hrsg_plant_sim"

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
    description=(
        "HRSG superheater/desuperheater plant model (paper eq. 1-2, the one home of the "
        "physics), scenarios, simulator and its node."
    ),
    license="Apache-2.0",
    entry_points={"console_scripts": ["plant_sim = hrsg_plant_sim.node:main"]},
)
