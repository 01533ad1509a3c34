from setuptools import setup

package_name = "hrsg_plant_sim"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hrsg-ftc maintainers",
    maintainer_email="maintainers@hrsg-ftc.dev",
    description="HRSG superheater/desuperheater plant model (paper eq. 1-2), scenario loader, simulator and DCS-log replay node.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["node = hrsg_plant_sim.node:main"]},
)
