from setuptools import setup

package_name = "hrsg_pinn"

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
    description="Online physics-informed neural network (torch) estimating the spray-valve loss of effectiveness phi (paper eq. 4-6), and its node.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["node = hrsg_pinn.node:main"]},
)
