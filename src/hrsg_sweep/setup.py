from setuptools import find_packages, setup

package_name = "hrsg_sweep"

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
    description="Monte-Carlo campaigns and historian back-fills on Dask distributed (embedded "
                "LocalCluster on 127.0.0.1 by default): spec, seeds, engine, results store, "
                "summary, backfill.",
    license="Apache-2.0",
)
